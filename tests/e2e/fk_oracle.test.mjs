// fk_oracle.test.mjs - `bvhd fk` (the whole-clip SIMD path, over threads) on
// every frame of every shared clip against scipy (tests/oracle/fk_scipy.py):
// positions within 1e-5 x skeleton height. Needs Debian's python3 with
// numpy and scipy (/usr/bin/python3); skips without them or the corpus,
// except under CI=true, where either absence fails.
import { spawnSync } from 'node:child_process';
import { existsSync, readdirSync } from 'node:fs';
import path from 'node:path';
import { test } from 'node:test';
import assert from 'node:assert/strict';

import { bvhdBin, projectRoot, sharedCorpus } from './helpers.mjs';

const python = '/usr/bin/python3';
const corpus = sharedCorpus();

function scipyMissing() {
  if (!existsSync(python)) return `${python} not found`;
  const probe = spawnSync(python, ['-c', 'import numpy, scipy.spatial.transform']);
  return probe.status === 0 ? null : `${python} has no numpy/scipy`;
}

const missing = corpus.skip || scipyMissing();
if (missing && !corpus.skip && process.env.CI === 'true') throw new Error(`CI=true but ${missing}`);

test('whole-clip FK matches scipy on every frame of the shared clips', { skip: missing || false, timeout: 600000 }, () => {
  const files = readdirSync(corpus.dir).filter((f) => f.endsWith('.bvh')).sort()
    .map((f) => path.join(corpus.dir, f));
  assert.ok(files.length > 0);
  const result = spawnSync(python, [path.join(projectRoot, 'tests', 'oracle', 'fk_scipy.py'), bvhdBin, ...files],
    { maxBuffer: 1 << 26, timeout: 590000 });
  const out = result.stdout.toString();
  process.stdout.write(out);
  assert.equal(result.status, 0, `oracle failed:\n${out}${result.stderr}`);
  assert.equal(out.trim().split('\n').filter((l) => l.endsWith(' ok')).length, files.length);
});

test('float32 whole-clip FK (fk --format f32) matches scipy on every frame of the shared clips', { skip: missing || false, timeout: 600000 }, () => {
  const files = readdirSync(corpus.dir).filter((f) => f.endsWith('.bvh')).sort()
    .map((f) => path.join(corpus.dir, f));
  assert.ok(files.length > 0);
  const result = spawnSync(python, [path.join(projectRoot, 'tests', 'oracle', 'fk_scipy.py'), '--f32', bvhdBin, ...files],
    { maxBuffer: 1 << 26, timeout: 590000 });
  const out = result.stdout.toString();
  process.stdout.write(out);
  assert.equal(result.status, 0, `oracle failed:\n${out}${result.stderr}`);
  assert.equal(out.trim().split('\n').filter((l) => l.endsWith(' ok')).length, files.length);
});
