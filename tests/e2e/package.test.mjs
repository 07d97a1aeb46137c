// package.test.mjs - what ships: the Dockerfile, make install / uninstall and
// the systemd unit. No Docker engine and no systemd run here, so:
//   - the Dockerfile is read: every path it COPYs exists, every package it
//     apt-get installs is in Debian bookworm (apt-cache), the runtime stage's
//     libraries are the packages of what the installed binary links (readelf,
//     dpkg -S), the build stage runs the unit tests, the runtime stage has a
//     non-root USER, a VOLUME, a HEALTHCHECK and EXPOSE;
//   - make install runs twice: once with DESTDIR (the files land in the
//     conventional places), once with PREFIX, SYSCONFDIR and LOCALSTATEDIR
//     inside a temporary folder, so the paths compiled into the binary exist
//     and it can be started from another folder with no path flags;
//   - the unit that second install writes is checked by systemd-analyze.
// Programs needed: make, cc (the build), readelf, dpkg, apt-cache,
// systemd-analyze. Missing ones skip, except under CI=true, where they fail.
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, spawnSync } from 'node:child_process';
import { existsSync, readFileSync, readdirSync, rmSync, statSync, writeFileSync } from 'node:fs';
import path from 'node:path';
import { neededLibraries, projectRoot, tempDir } from './helpers.mjs';

const inCi = process.env.CI === 'true';
const temps = [];
const children = new Set();
after(() => {
  for (const child of children) child.kill('SIGKILL');
  for (const dir of temps) rmSync(dir, { recursive: true, force: true });
});

// Run a program; returns {status, stdout, stderr} as text. Bounded in time.
function run(program, args, options = {}) {
  const result = spawnSync(program, args, {
    encoding: 'utf8', timeout: 240000, maxBuffer: 1 << 26, ...options,
  });
  if (result.error) throw result.error;
  return { status: result.status, stdout: result.stdout, stderr: result.stderr };
}

function hasProgram(name) {
  return spawnSync('sh', ['-c', `command -v ${name}`], { encoding: 'utf8' }).status === 0;
}

// A reason to skip when a program is missing; under CI=true, an error.
function missing(...programs) {
  const absent = programs.filter((p) => !hasProgram(p));
  if (absent.length === 0) return false;
  const message = `missing program(s): ${absent.join(', ')} (Debian: systemd for systemd-analyze, binutils for readelf, apt for apt-cache)`;
  if (inCi) throw new Error(`CI=true: ${message}`);
  return message;
}

// make TARGET VARS... in the project, without the parent make's jobserver,
// one job at lowest priority: other test files time a live stream meanwhile.
function make(args) {
  const env = { ...process.env };
  for (const key of ['MAKEFLAGS', 'MFLAGS', 'MAKELEVEL', 'MAKEOVERRIDES']) delete env[key];
  const result = run('nice', ['-n', '19', 'make', '-s', ...args], { cwd: projectRoot, env });
  assert.equal(result.status, 0, `make ${args.join(' ')} failed:\n${result.stdout}\n${result.stderr}`);
  return result.stdout;
}

// Every file below dir, relative to it, sorted.
function filesBelow(dir) {
  const out = [];
  const walk = (sub) => {
    for (const entry of readdirSync(path.join(dir, sub), { withFileTypes: true })) {
      const rel = path.join(sub, entry.name);
      if (entry.isDirectory()) walk(rel);
      else out.push(rel);
    }
  };
  walk('');
  return out.sort();
}

// ---- the Dockerfile, as stages of instructions -----------------------------

// [{from, name, instructions: [{op, args}]}]: continuation lines joined,
// comments dropped.
function readDockerfile() {
  const text = readFileSync(path.join(projectRoot, 'Dockerfile'), 'utf8');
  const lines = [];
  let pending = '';
  for (const raw of text.split('\n')) {
    if (/^\s*#/.test(raw)) continue;
    if (raw.endsWith('\\')) {
      pending += raw.slice(0, -1) + ' ';
      continue;
    }
    const line = (pending + raw).trim();
    pending = '';
    if (line) lines.push(line);
  }
  const stages = [];
  for (const line of lines) {
    const [, op, args] = /^(\S+)\s*(.*)$/.exec(line);
    if (op.toUpperCase() === 'FROM') {
      const m = /^(\S+)(?:\s+AS\s+(\S+))?$/i.exec(args);
      stages.push({ from: m[1], name: m[2] || null, instructions: [] });
    } else {
      stages.at(-1).instructions.push({ op: op.toUpperCase(), args });
    }
  }
  return stages;
}

// The packages of every `apt-get install` in a stage's RUN lines.
function aptPackages(stage) {
  const packages = [];
  for (const { op, args } of stage.instructions) {
    if (op !== 'RUN') continue;
    for (const command of args.split(/&&|;/)) {
      const words = command.trim().split(/\s+/);
      const at = words.indexOf('install');
      if (words[0] !== 'apt-get' || at < 0) continue;
      packages.push(...words.slice(at + 1).filter((w) => !w.startsWith('-')));
    }
  }
  return packages;
}

const ops = (stage, op) => stage.instructions.filter((i) => i.op === op);

// The Debian package of the library file a binary loads for `soname`
// (ldd's path; matched on its last two parts, since with merged /usr dpkg
// may know it under /lib or /usr/lib), or null.
function packageOf(binary, soname) {
  const line = run('ldd', [binary]).stdout.split('\n').find((l) => l.trim().startsWith(`${soname} => `));
  if (!line) return null;
  const loaded = line.split('=>')[1].trim().split(' ')[0];
  const result = run('dpkg', ['-S', `*/${path.basename(path.dirname(loaded))}/${soname}`]);
  if (result.status !== 0) return null;
  return result.stdout.split('\n')[0].split(':')[0];
}

// ---- shared set-up: the two installs ---------------------------------------

const installed = {}; // {dest, root}: the DESTDIR tree and the prefix tree
const destVars = (dest) => [`DESTDIR=${dest}`, 'PREFIX=/usr/local'];
const rootVars = (root) => [`PREFIX=${root}/usr`, `SYSCONFDIR=${root}/etc`, `LOCALSTATEDIR=${root}/var`];
const buildMissing = missing('make', 'cc', 'nice');

before(() => {
  if (buildMissing) return;
  installed.dest = tempDir('bvhd-destdir-');
  installed.root = tempDir('bvhd-prefix-');
  temps.push(installed.dest, installed.root);
  make(['install', ...destVars(installed.dest)]);
});

describe('Dockerfile', () => {
  const stages = readDockerfile();
  const build = stages.find((s) => s.name === 'build');
  const runtime = stages.at(-1);

  test('has a build stage and a separate runtime stage, both Debian bookworm', () => {
    assert.ok(build, 'a stage named build');
    assert.notEqual(runtime, build);
    for (const stage of stages) assert.match(stage.from, /^debian:bookworm(-slim)?$/);
  });

  test('every path it COPYs from the context exists and is not .dockerignored', () => {
    const ignored = readFileSync(path.join(projectRoot, '.dockerignore'), 'utf8')
      .split('\n').map((l) => l.trim()).filter((l) => l && !l.startsWith('#'));
    let count = 0;
    for (const stage of stages) {
      for (const { args } of ops(stage, 'COPY')) {
        if (/--from=/.test(args)) continue;
        const words = args.split(/\s+/).filter((w) => !w.startsWith('--'));
        for (const source of words.slice(0, -1)) {
          count++;
          assert.ok(existsSync(path.join(projectRoot, source)), `COPY ${source}: not in the repository`);
          assert.ok(!ignored.includes(source.split('/')[0]), `COPY ${source}: excluded by .dockerignore`);
        }
      }
    }
    assert.ok(count >= 5, `only ${count} COPY sources found`);
  });

  test('every package it apt-get installs is in Debian bookworm', (t) => {
    const reason = missing('apt-cache');
    if (reason) return t.skip(reason);
    const osRelease = readFileSync('/etc/os-release', 'utf8');
    if (!/^VERSION_CODENAME=bookworm$/m.test(osRelease)) {
      const message = 'this machine is not Debian bookworm: apt-cache cannot answer for bookworm';
      if (inCi) throw new Error(message);
      return t.skip(message);
    }
    const packages = [...aptPackages(build), ...aptPackages(runtime)];
    assert.ok(packages.includes('libmicrohttpd12') && packages.includes('build-essential'));
    // apt-cache knows nothing before a first `apt-get update`
    if (run('apt-cache', ['show', 'libc6']).status !== 0) {
      assert.equal(run('apt-get', ['update', '-qq']).status, 0, 'apt-get update failed');
    }
    const show = run('apt-cache', ['show', '--no-all-versions', ...packages]);
    assert.equal(show.status, 0, `apt-cache show: ${show.stderr}`);
    // apt-cache policy: one "NAME:" section per package, in the order asked
    const sections = run('apt-cache', ['policy', ...packages]).stdout.split(/^(?=\S+:$)/m);
    assert.equal(sections.length, packages.length);
    packages.forEach((name, i) => {
      const policy = sections[i];
      assert.ok(policy.startsWith(`${name}:`), policy);
      assert.doesNotMatch(policy, /Candidate: \(none\)/, `${name} has no installable version`);
      assert.match(policy, / bookworm(-updates|-security)?\/main /, `${name} is not from a bookworm source:\n${policy}`);
    });
  });

  test('the runtime stage installs the packages of the libraries bvhd and bvhd-server link, and no others', (t) => {
    const reason = buildMissing || missing('readelf', 'ldd', 'dpkg', 'dpkg-query');
    if (reason) return t.skip(reason);
    const binaryOf = new Map(); // each NEEDED soname, and the first program naming it
    for (const name of ['bvhd', 'bvhd-server']) {
      const binary = path.join(installed.dest, 'usr/local/bin', name);
      for (const soname of neededLibraries(binary)) {
        if (!binaryOf.has(soname)) binaryOf.set(soname, binary);
      }
    }
    assert.ok(binaryOf.size >= 6, `NEEDED entries: ${[...binaryOf.keys()]}`);
    const runtimePackages = aptPackages(runtime);
    // every Debian image holds the Essential packages and what they depend on
    const essentialNeeds = new Set();
    const status = run('dpkg-query', ['-W', '-f=${Package}\t${Essential}\t${Pre-Depends}, ${Depends}\n']).stdout;
    for (const [name, essential, depends] of status.split('\n').map((l) => l.split('\t'))) {
      if (essential !== 'yes') continue;
      essentialNeeds.add(name);
      for (const dep of depends.split(/[,|]/)) essentialNeeds.add(dep.trim().split(/[\s:(]/)[0]);
    }
    const needed = new Set();
    for (const [soname, binary] of binaryOf) {
      const owner = packageOf(binary, soname);
      assert.ok(owner, `no Debian package ships ${soname}`);
      if (essentialNeeds.has(owner)) continue; // in every Debian image (libc6)
      needed.add(owner);
      assert.ok(runtimePackages.includes(owner), `${soname} is in ${owner}, which the runtime stage does not install`);
    }
    const libraries = runtimePackages.filter((p) => p.startsWith('lib'));
    assert.deepEqual(libraries.sort(), [...needed].sort(), 'runtime library packages differ from what bvhd and bvhd-server link');
  });

  test('the build stage installs cmocka and runs the unit tests before installing', () => {
    assert.ok(aptPackages(build).includes('libcmocka-dev'));
    const runs = ops(build, 'RUN').map((i) => i.args);
    const unit = runs.findIndex((r) => /\bmake unit-test\b/.test(r));
    const install = runs.findIndex((r) => /\bmake install\b.*\bDESTDIR=\/out\b/.test(r));
    assert.ok(unit >= 0, 'no RUN make unit-test in the build stage');
    assert.ok(install > unit, 'make install DESTDIR=/out must come after the unit tests');
    assert.ok(ops(runtime, 'COPY').some((i) => /^--from=build\s+\/out\/?\s+\/$/.test(i.args)),
      'the runtime stage copies the installed tree /out to /');
  });

  test('the runtime stage runs as a non-root user, with a volume, a health check and ports', (t) => {
    if (buildMissing) return t.skip(buildMissing);
    const users = ops(runtime, 'USER');
    assert.equal(users.length, 1);
    const user = users[0].args.split(':')[0];
    assert.ok(!['root', '0'].includes(user), `USER ${user}`);
    assert.ok(ops(runtime, 'RUN').some((i) => new RegExp(`useradd\\b.*--system\\b.*\\s${user}$`).test(i.args)),
      `user ${user} is created as a system user`);

    // what the image holds is what make install put in DESTDIR=/out
    const config = JSON.parse(readFileSync(path.join(installed.dest, 'etc/bvhd/bvhd.json'), 'utf8'));
    const volumes = ops(runtime, 'VOLUME').map((i) => i.args);
    assert.deepEqual(volumes, [config.clips_dir], 'the clips directory is the volume');

    const health = ops(runtime, 'HEALTHCHECK');
    assert.equal(health.length, 1);
    assert.match(health[0].args, /CMD curl -fsS .*http:\/\/127\.0\.0\.1:8080\/healthz/);
    assert.ok(aptPackages(runtime).includes('curl'), 'the health check needs curl in the runtime image');

    const exposed = ops(runtime, 'EXPOSE').flatMap((i) => i.args.split(/\s+/)).map(Number);
    assert.deepEqual(exposed.sort(), [config.port, config.ws_port].sort());

    const cmd = JSON.parse(ops(runtime, 'CMD')[0].args);
    assert.deepEqual(cmd.slice(0, 2), ['bvhd', 'serve']);
    const configPath = cmd[cmd.indexOf('--config') + 1];
    assert.ok(existsSync(path.join(installed.dest, configPath)), `${configPath} is installed`);
    assert.equal(cmd[cmd.indexOf('--bind') + 1], '0.0.0.0');
  });
});

describe('make install with DESTDIR', () => {
  test('puts the binary, viewer, config, clip and unit in their conventional places', (t) => {
    if (buildMissing) return t.skip(buildMissing);
    const dest = installed.dest;
    for (const name of ['bvhd', 'bvhd-server']) {
      assert.ok(statSync(path.join(dest, 'usr/local/bin', name)).mode & 0o111, `${name} is executable`);
    }
    const webDir = path.join(dest, 'usr/local/share/bvhd/web');
    const repoWeb = path.join(projectRoot, 'web');
    assert.deepEqual(filesBelow(webDir), filesBelow(repoWeb));
    for (const file of filesBelow(repoWeb)) {
      assert.ok(readFileSync(path.join(webDir, file)).equals(readFileSync(path.join(repoWeb, file))), file);
    }
    const clip = path.join(dest, 'var/lib/bvhd/clips/walk.bvh');
    assert.ok(readFileSync(clip).equals(readFileSync(path.join(projectRoot, 'clips/walk.bvh'))));

    // the installed config is the project's, pointing at the installed paths
    const shipped = JSON.parse(readFileSync(path.join(projectRoot, 'config/bvhd.json'), 'utf8'));
    const config = JSON.parse(readFileSync(path.join(dest, 'etc/bvhd/bvhd.json'), 'utf8'));
    assert.deepEqual(config, { ...shipped, web_dir: '/usr/local/share/bvhd/web', clips_dir: '/var/lib/bvhd/clips' });

    const unit = readFileSync(path.join(dest, 'usr/local/lib/systemd/system/bvhd.service'), 'utf8');
    assert.equal(unit, readFileSync(path.join(projectRoot, 'config/bvhd.service'), 'utf8'),
      'with the default paths the installed unit is config/bvhd.service itself');
  });

  test('keeps a changed config and changed or uploaded clips, on install and uninstall', (t) => {
    if (buildMissing) return t.skip(buildMissing);
    const dest = tempDir('bvhd-destdir2-');
    temps.push(dest);
    make(['install', ...destVars(dest)]);
    const configPath = path.join(dest, 'etc/bvhd/bvhd.json');
    const clips = path.join(dest, 'var/lib/bvhd/clips');
    const operatorConfig = '{ "port": 9000 }\n';
    writeFileSync(configPath, operatorConfig);
    writeFileSync(path.join(clips, 'upload.bvh'), 'an upload');
    make(['install', ...destVars(dest)]);
    assert.equal(readFileSync(configPath, 'utf8'), operatorConfig, 'install keeps an existing config');

    make(['uninstall', ...destVars(dest)]);
    assert.equal(readFileSync(configPath, 'utf8'), operatorConfig, 'uninstall keeps a changed config');
    assert.deepEqual(readdirSync(clips), ['upload.bvh'], 'the unchanged walk.bvh goes, the upload stays');
    for (const gone of ['usr/local/bin/bvhd', 'usr/local/bin/bvhd-server', 'usr/local/share/bvhd', 'usr/local/lib/systemd/system/bvhd.service']) {
      assert.ok(!existsSync(path.join(dest, gone)), `${gone} is removed`);
    }
  });
});

describe('an installed bvhd (PREFIX, SYSCONFDIR, LOCALSTATEDIR in a temporary folder)', () => {
  before(() => {
    if (!buildMissing) make(['install', ...rootVars(installed.root)]);
  });

  // Started from an empty folder, with no path flags: it must find the
  // installed config, which names the installed viewer and clips.
  test('serves /healthz, the viewer and the walk clip, and takes uploads into its clips dir', async (t) => {
    if (buildMissing) return t.skip(buildMissing);
    const root = installed.root;
    const elsewhere = tempDir('bvhd-cwd-');
    temps.push(elsewhere);
    const binary = path.join(root, 'usr/bin/bvhd');

    const help = run(binary, ['serve', '--help-config']).stdout;
    assert.match(help, new RegExp(`config ${root}/etc/bvhd/bvhd\\.json`));

    const child = spawn(binary, ['serve', '--port', '0', '--ws-port', '0'], {
      cwd: elsewhere, env: { ...process.env, BVHD_ADMIN_TOKEN: 'package-test' },
      stdio: ['ignore', 'ignore', 'pipe'],
    });
    children.add(child);
    child.once('exit', () => children.delete(child));
    let log = '';
    child.stderr.setEncoding('utf8');
    const port = await new Promise((resolve, reject) => {
      const timer = setTimeout(() => reject(new Error(`no listening line in 15 s:\n${log}`)), 15000);
      child.stderr.on('data', (chunk) => {
        log += chunk;
        const m = /listening on http:\/\/127\.0\.0\.1:(\d+)\//.exec(log);
        if (m) {
          clearTimeout(timer);
          resolve(Number(m[1]));
        }
      });
      child.once('exit', (code) => reject(new Error(`bvhd exited ${code}:\n${log}`)));
    });
    assert.match(log, new RegExp(`1 clips loaded, 0 refused, from ${root}/var/lib/bvhd/clips`));
    const base = `http://127.0.0.1:${port}`;
    const health = await fetch(`${base}/healthz`);
    assert.equal(health.status, 200);
    const page = await fetch(`${base}/`);
    assert.equal(page.status, 200);
    assert.equal(await page.text(), readFileSync(path.join(projectRoot, 'web/index.html'), 'utf8'));
    const list = await (await fetch(`${base}/clips`)).json();
    assert.deepEqual(list.clips.map((c) => c.id), ['walk']);
    const walk = await fetch(`${base}/clips/walk`);
    assert.equal(walk.status, 200);
    const put = await fetch(`${base}/clips/uploaded`, {
      method: 'PUT', headers: { Authorization: 'Bearer package-test' },
      body: readFileSync(path.join(projectRoot, 'clips/walk.bvh')),
    });
    assert.equal(put.status, 201);
    assert.ok(existsSync(path.join(root, 'var/lib/bvhd/clips/uploaded.bvh')));

    child.kill('SIGTERM');
    const code = await new Promise((resolve) => child.once('exit', resolve));
    assert.equal(code, 0, log);
  });

  // systemd-analyze verify checks that every Exec*= program exists on this
  // machine. config/bvhd.service names /usr/local/bin/bvhd, which a test must
  // not install; `--root=DIR` would look for /bin/kill and sysinit.target in
  // DIR too. So the unit checked is the one `make install` wrote for the
  // temporary prefix (ExecStart names the installed temporary binary), and
  // it is checked to differ from config/bvhd.service only in those paths.
  test('its systemd unit passes systemd-analyze verify and security', (t) => {
    const reason = buildMissing || missing('systemd-analyze');
    if (reason) return t.skip(reason);
    const root = installed.root;
    const unitPath = path.join(root, 'usr/lib/systemd/system/bvhd.service');
    const unit = readFileSync(unitPath, 'utf8');
    assert.match(unit, new RegExp(`^ExecStart=${root}/usr/bin/bvhd serve --config ${root}/etc/bvhd/bvhd\\.json$`, 'm'));
    const back = unit.replaceAll(`${root}/usr/bin/bvhd`, '/usr/local/bin/bvhd').replaceAll(`${root}/etc/bvhd/`, '/etc/bvhd/');
    assert.equal(back, readFileSync(path.join(projectRoot, 'config/bvhd.service'), 'utf8'));

    const verify = run('systemd-analyze', ['verify', unitPath]);
    assert.equal(verify.status, 0, verify.stderr);
    assert.equal(verify.stdout + verify.stderr, '', 'no warnings (an unknown key is only a warning)');

    // --threshold counts tenths of the printed exposure (20 = 2.0 of 10)
    const security = run('systemd-analyze', ['security', '--offline=yes', '--threshold=20', unitPath]);
    const exposure = /Overall exposure level for bvhd\.service: ([0-9.]+)/.exec(security.stdout);
    assert.ok(exposure, security.stdout + security.stderr);
    assert.ok(Number(exposure[1]) <= 2.0 && security.status === 0, `exposure ${exposure[1]} above 2.0`);
    for (const line of ['ExecReload=/bin/kill -HUP $MAINPID', 'KillSignal=SIGTERM', 'Restart=on-failure',
      'ProtectSystem=strict', 'StateDirectory=bvhd', 'NoNewPrivileges=yes', 'CapabilityBoundingSet=',
      'SystemCallFilter=@system-service']) {
      assert.ok(unit.split('\n').includes(line), `the unit has ${line}`);
    }
  });

  test('make uninstall removes what install put and keeps the upload', (t) => {
    if (buildMissing) return t.skip(buildMissing);
    const root = installed.root;
    make(['uninstall', ...rootVars(root)]);
    assert.deepEqual(filesBelow(root), ['var/lib/bvhd/clips/uploaded.bvh']);
  });
});

test('a plain build knows no installed paths (a checkout stays relative to its folder)', (t) => {
  const bin = process.env.BVHD_BIN || path.join(projectRoot, 'build', 'bvhd');
  if (!existsSync(bin)) return t.skip(`no ${bin}`);
  const help = run(bin, ['serve', '--help-config']);
  assert.equal(help.status, 0);
  assert.doesNotMatch(help.stdout, /installed paths/);
});
