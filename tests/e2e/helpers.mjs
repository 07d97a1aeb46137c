// helpers.mjs - shared pieces of the end-to-end tests (node --test).
import { spawnSync } from 'node:child_process';
import { existsSync, mkdtempSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

export const projectRoot = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');

// The binary under test: the sanitized build that `make e2e-test` passes in.
export const bvhdBin = process.env.BVHD_BIN || path.join(projectRoot, 'build', 'bvhd');

// Run bvhd with arguments; returns {status, stdout (Buffer), stderr (string)}.
export function runBvhd(args, options = {}) {
  const result = spawnSync(bvhdBin, args, { maxBuffer: 1 << 30, ...options });
  if (result.error) throw result.error;
  return { status: result.status, stdout: result.stdout, stderr: result.stderr.toString() };
}

// Run bvhd and parse its stdout as JSON, asserting success.
export function runJson(args) {
  const result = runBvhd(args);
  if (result.status !== 0) {
    throw new Error(`bvhd ${args.join(' ')} exited ${result.status}: ${result.stderr}`);
  }
  return JSON.parse(result.stdout.toString());
}

// The path of a program on PATH (or in /usr/sbin, where Debian puts nginx), or null.
export function findProgram(name) {
  const dirs = [...(process.env.PATH || '').split(':'), '/usr/sbin', '/sbin'];
  for (const dir of dirs) {
    const candidate = path.join(dir, name);
    if (dir && existsSync(candidate)) return candidate;
  }
  return null;
}

// The shared libraries an ELF file names (readelf -d's NEEDED entries, from
// binutils, which comes with the compiler).
export function neededLibraries(file) {
  const result = spawnSync('readelf', ['-d', file], { encoding: 'utf8' });
  if (result.error) throw result.error;
  if (result.status !== 0) throw new Error(`readelf -d ${file}: ${result.stderr}`);
  return [...result.stdout.matchAll(/\(NEEDED\)\s+Shared library: \[([^\]]+)\]/g)].map((m) => m[1]);
}

// The shared motion-capture corpus, or null (with the reason) when absent.
// Under CI=true its absence is an error, never a skip.
export function sharedCorpus() {
  const dir = process.env.BVHD_SHARED_BVH || path.resolve(projectRoot, '..', 'shared', 'bvh');
  if (existsSync(dir)) return { dir, skip: false };
  if (process.env.CI === 'true') {
    throw new Error(`CI=true but the shared BVH corpus is missing at ${dir}`);
  }
  return { dir: null, skip: `shared BVH corpus not found at ${dir}` };
}

// A tiny clip: root Hips (6 channels, rotations ZXY), one child Spine
// (3 channels), one End Site; frames of 0.5 s, one row of 9 values each.
export function tinyBvh(rows) {
  return `HIERARCHY
ROOT Hips
{
  OFFSET 0 10 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 3 0
    }
  }
}
MOTION
Frames: ${rows.length}
Frame Time: 0.5
${rows.map((row) => row.join(' ')).join('\n')}
`;
}

export function tempDir(prefix = 'bvhd-test-') {
  return mkdtempSync(path.join(tmpdir(), prefix));
}
