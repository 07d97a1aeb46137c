// nginx.test.mjs - one public origin: config/nginx.conf, as committed, in
// front of two bvhd replicas with public_stream_url "/stream".
//
// Debian's nginx runs as a child in the foreground on loopback high ports,
// with its prefix, pid, logs and temp paths in a temporary directory and a
// self-signed certificate made here by openssl. The test substitutes only
// the listen ports, the replicas' ports and the certificate paths of the
// committed file. It checks that nginx -t accepts the file, that Chromium
// loads the viewer over https:// and streams over wss:// through nginx
// (not the HTTP fallback), that curl can POST /ik through it, and that a
// dead replica costs no failed request.
//
// Needs nginx, openssl, curl and Chromium: skipped with a message when one
// is missing, a failure under CI=true.
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { execFile, spawn, spawnSync } from 'node:child_process';
import { chmodSync, copyFileSync, existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import net from 'node:net';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { promisify } from 'node:util';
import { chromium } from 'playwright-core';
import { streamUrlOf } from '../../web/js/stream.js';
import { findProgram } from './helpers.mjs';
import { freePort } from './server.mjs';
import { startDaemon } from './viewer_support.mjs';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const bin = process.env.BVHD_BIN || path.join(root, 'build', 'san', 'bvhd');
const chromiumPath = process.env.CHROMIUM || '/usr/bin/chromium';
const committedConf = path.join(root, 'config', 'nginx.conf');
const run = promisify(execFile);

// The committed file's placeholders, each replaced by the test.
const PLACEHOLDER = {
  cert: '/etc/ssl/bvhd/fullchain.pem',
  key: '/etc/ssl/bvhd/privkey.pem',
  https: 'listen 443 ssl;',
  http: 'listen 80;',
  replicas: ['127.0.0.1:8080', '127.0.0.1:8081', '127.0.0.1:8082', '127.0.0.1:8083'],
};

// ---- the viewer's stream URL (no programs needed) -----------------------------

test('streamUrlOf: a path is the page origin (wss: under https:), a ws(s) URL is as given, none is the port', () => {
  const info = (url) => ({ port: 8081, path: '/stream', protocol: 'bvhd.v1', url });
  const page = (href) => new URL(href);
  assert.equal(streamUrlOf(info(null), page('http://viewer.test:8080/')), 'ws://viewer.test:8081/stream');
  assert.equal(streamUrlOf(info(''), page('https://viewer.test/')), 'ws://viewer.test:8081/stream');
  assert.equal(streamUrlOf({ port: 8081 }, page('http://[::1]:8080/')), 'ws://[::1]:8081/stream');
  assert.equal(streamUrlOf(info('/stream'), page('https://viewer.test/?clip=walk')), 'wss://viewer.test/stream');
  assert.equal(streamUrlOf(info('/stream'), page('https://viewer.test:9443/a/b')), 'wss://viewer.test:9443/stream');
  assert.equal(streamUrlOf(info('/bvhd/stream'), page('http://127.0.0.1:9000/')), 'ws://127.0.0.1:9000/bvhd/stream');
  assert.equal(streamUrlOf(info('wss://stream.test/s'), page('https://viewer.test/')), 'wss://stream.test/s');
  assert.equal(streamUrlOf(info('ws://127.0.0.1:9001/stream'), page('http://127.0.0.1:9000/')), 'ws://127.0.0.1:9001/stream');
});

// ---- programs ------------------------------------------------------------------

const programs = {
  nginx: process.env.NGINX || findProgram('nginx'),
  openssl: findProgram('openssl'),
  curl: findProgram('curl'),
  chromium: existsSync(chromiumPath) ? chromiumPath : null,
};
const missing = Object.entries(programs).filter(([, where]) => !where).map(([name]) => name);
const skip = missing.length ? `missing: ${missing.join(', ')} (apt-get install nginx openssl curl chromium)` : false;
if (skip && process.env.CI === 'true') throw new Error(`CI=true but ${skip}`);

// Resolves once something accepts TCP connections on port; rejects after ms.
async function waitForPort(port, ms, why) {
  const deadline = Date.now() + ms;
  for (;;) {
    const ok = await new Promise((resolve) => {
      const socket = net.connect({ host: '127.0.0.1', port });
      socket.once('connect', () => { socket.destroy(); resolve(true); });
      socket.once('error', () => resolve(false));
    });
    if (ok) return;
    if (Date.now() > deadline) throw new Error(`nothing listens on 127.0.0.1:${port} after ${ms} ms: ${why()}`);
    await new Promise((resolve) => setTimeout(resolve, 50));
  }
}

// Resolves once check() is true, polling every 50 ms; rejects after ms.
async function waitFor(check, ms, message) {
  const deadline = Date.now() + ms;
  while (!check()) {
    if (Date.now() > deadline) throw new Error(`${message} within ${ms} ms`);
    await new Promise((resolve) => setTimeout(resolve, 50));
  }
}

// The committed config with each placeholder replaced, all at once (so a
// replacement is never replaced again); throws when one has gone missing.
function substitute(text, replacements) {
  for (const from of Object.keys(replacements)) {
    if (!text.includes(from)) throw new Error(`config/nginx.conf no longer contains '${from}'`);
  }
  const escaped = Object.keys(replacements).map((s) => s.replace(/[.*+?^${}()|[\]\\]/g, '\\$&'));
  return text.replace(new RegExp(escaped.join('|'), 'g'), (match) => replacements[match]);
}

// A main nginx.conf around an http-level file: everything nginx writes
// stays under dir.
function mainConf(dir, include) {
  return `worker_processes 1;
pid ${dir}/nginx.pid;
error_log ${dir}/error.log warn;
events { worker_connections 256; }
http {
    access_log ${dir}/access.log;
    client_body_temp_path ${dir}/client_body;
    proxy_temp_path ${dir}/proxy;
    fastcgi_temp_path ${dir}/fastcgi;
    uwsgi_temp_path ${dir}/uwsgi;
    scgi_temp_path ${dir}/scgi;
    include ${include};
}
`;
}

// nginx -t on a main config: {status, output}.
function nginxTest(dir, conf) {
  const result = spawnSync(programs.nginx, ['-t', '-p', `${dir}/`, '-c', conf, '-e', path.join(dir, 'error.log')],
    { encoding: 'utf8', timeout: 10000 });
  return { status: result.status, output: `${result.stdout}${result.stderr}` };
}

describe('nginx with TLS in front of two bvhd (config/nginx.conf)', { skip, timeout: 60000 }, () => {
  let dir, cert, key, replicas = [], nginx, nginxLog = '', httpsPort, httpPort, origin, browser;

  const curl = async (args) => {
    const { stdout } = await run(programs.curl, ['-sS', '--max-time', '10', '--cacert', cert, ...args],
      { encoding: 'utf8', timeout: 15000 });
    return stdout;
  };

  before(async () => {
    assert.ok(existsSync(bin), `no bvhd binary at ${bin} (make build/san/bvhd, or set BVHD_BIN)`);
    dir = mkdtempSync(path.join(tmpdir(), 'bvhd-nginx-'));
    chmodSync(dir, 0o755); // nginx's workers (nobody, when the master is root) write temp files here
    cert = path.join(dir, 'cert.pem');
    key = path.join(dir, 'key.pem');
    const made = spawnSync(programs.openssl, ['req', '-x509', '-newkey', 'rsa:2048', '-nodes', '-days', '2',
      '-keyout', key, '-out', cert, '-subj', '/CN=127.0.0.1',
      '-addext', 'subjectAltName=IP:127.0.0.1,DNS:localhost'], { encoding: 'utf8', timeout: 20000 });
    assert.equal(made.status, 0, `openssl req: ${made.stderr}`);

    const clips = path.join(dir, 'clips');
    mkdirSync(clips);
    copyFileSync(path.join(root, 'clips', 'walk.bvh'), path.join(clips, 'walk.bvh'));
    const bvhdConf = path.join(dir, 'bvhd.json');
    writeFileSync(bvhdConf, JSON.stringify({ public_stream_url: '/stream', access_log: false }));
    for (let i = 0; i < 2; i++) {
      replicas.push(await startDaemon(bin, ['--config', bvhdConf, '--clips', clips, '--web', path.join(root, 'web'),
        '--port', '0', '--ws-port', '0'], { cwd: dir }));
    }
    httpsPort = await freePort();
    httpPort = await freePort();
    origin = `https://127.0.0.1:${httpsPort}`;
  });

  after(async () => {
    if (browser) await browser.close().catch(() => {});
    if (nginx && nginx.exitCode === null && nginx.signalCode === null) {
      const exited = new Promise((resolve) => nginx.once('exit', resolve));
      nginx.kill('SIGTERM'); // the master stops its workers
      const timer = setTimeout(() => nginx.kill('SIGKILL'), 5000);
      await exited;
      clearTimeout(timer);
    }
    await Promise.all(replicas.map((r) => r.stop()));
    if (dir) rmSync(dir, { recursive: true, force: true });
  });

  test('nginx -t accepts the committed file (certificate paths filled in)', () => {
    const text = readFileSync(committedConf, 'utf8');
    const site = path.join(dir, 'committed.conf');
    writeFileSync(site, substitute(text, { [PLACEHOLDER.cert]: cert, [PLACEHOLDER.key]: key }));
    const main = path.join(dir, 'nginx-committed.conf');
    writeFileSync(main, mainConf(dir, site));
    const result = nginxTest(dir, main);
    assert.equal(result.status, 0, result.output);
    assert.match(result.output, /test is successful/);
  });

  test('nginx starts on loopback with the replicas and a self-signed certificate', async () => {
    const [a, b] = replicas;
    const site = path.join(dir, 'bvhd-site.conf');
    writeFileSync(site, substitute(readFileSync(committedConf, 'utf8'), {
      [PLACEHOLDER.cert]: cert,
      [PLACEHOLDER.key]: key,
      [PLACEHOLDER.https]: `listen 127.0.0.1:${httpsPort} ssl;`,
      [PLACEHOLDER.http]: `listen 127.0.0.1:${httpPort};`,
      [PLACEHOLDER.replicas[0]]: `127.0.0.1:${a.port}`,
      [PLACEHOLDER.replicas[1]]: `127.0.0.1:${a.wsPort}`,
      [PLACEHOLDER.replicas[2]]: `127.0.0.1:${b.port}`,
      [PLACEHOLDER.replicas[3]]: `127.0.0.1:${b.wsPort}`,
    }));
    const main = path.join(dir, 'nginx.conf');
    writeFileSync(main, mainConf(dir, site));
    const checked = nginxTest(dir, main);
    assert.equal(checked.status, 0, checked.output);

    nginx = spawn(programs.nginx, ['-p', `${dir}/`, '-c', main, '-e', path.join(dir, 'error.log'), '-g', 'daemon off;'],
      { stdio: ['ignore', 'ignore', 'pipe'] });
    nginx.stderr.setEncoding('utf8');
    nginx.stderr.on('data', (chunk) => { nginxLog += chunk; });
    const why = () => `nginx ${nginx.exitCode === null ? 'running' : `exited ${nginx.exitCode}`}; stderr: ${nginxLog}`;
    await waitForPort(httpsPort, 10000, why);
    await waitForPort(httpPort, 10000, why);

    // the API through TLS; /stream-info is the API's, not the stream location's
    const info = JSON.parse(await curl([`${origin}/stream-info`]));
    assert.equal(info.url, '/stream');
    assert.equal(info.protocol, 'bvhd.v1');
    assert.ok([a.wsPort, b.wsPort].includes(info.port), JSON.stringify(info));
    const list = JSON.parse(await curl([`${origin}/clips`]));
    assert.deepEqual(list.clips.map((c) => c.id), ['walk']);
    assert.equal(list.stream.url, '/stream');
    // plain http is sent to the https origin
    const redirect = await curl(['-o', '/dev/null', '-w', '%{http_code} %{redirect_url}', `http://127.0.0.1:${httpPort}/clips`]);
    assert.equal(redirect, '301 https://127.0.0.1/clips');
  });

  test('curl POSTs /ik through nginx', async () => {
    const body = JSON.stringify({ clip: 'walk', frame: 0, start: 'LeftArm', end: 'LeftHand_end', target: [40, 120, 20], solver: 'fabrik' });
    const out = await curl(['-w', '\n%{http_code}', '-H', 'Content-Type: application/json', '-d', body, `${origin}/ik`]);
    const [json, status] = out.split('\n');
    assert.equal(status, '200', out);
    const result = JSON.parse(json);
    assert.equal(result.clip, 'walk');
    assert.equal(result.solver, 'fabrik');
    assert.equal(typeof result.reached, 'boolean');
    assert.equal(result.chain[0], 'LeftArm');
    assert.equal(result.chain.at(-1), 'LeftHand_end');
  });

  test('the viewer over https:// streams over wss:// through nginx, not the HTTP fallback', async () => {
    browser = await chromium.launch({
      executablePath: chromiumPath,
      args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
        '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
    });
    const context = await browser.newContext({ ignoreHTTPSErrors: true, viewport: { width: 800, height: 500 } });
    const page = await context.newPage();
    const sockets = [];
    page.on('websocket', (ws) => {
      const entry = { url: ws.url(), frames: 0, closed: false };
      ws.on('framereceived', () => { entry.frames++; });
      ws.on('close', () => { entry.closed = true; });
      sockets.push(entry);
    });
    const requests = [];
    page.on('request', (request) => requests.push(request.url()));
    const pageErrors = [];
    page.on('pageerror', (error) => pageErrors.push(error.message));

    await page.goto(`${origin}/?debug&clip=walk`);
    await page.waitForFunction(() => window.bvhd && window.bvhd.state.connection.kind === 'stream'
      && window.bvhd.state.stats.framesReceived >= 20, null, { timeout: 20000, polling: 50 })
      .catch(async (error) => {
        const connection = await page.evaluate(() => window.bvhd && window.bvhd.state.connection).catch(() => null);
        throw new Error(`${error.message}; connection ${JSON.stringify(connection)}; sockets ${JSON.stringify(sockets)}`);
      });
    const connection = await page.evaluate(() => ({ ...window.bvhd.state.connection }));
    assert.deepEqual(connection, { kind: 'stream', connected: true, detail: 'streaming' });
    // exactly one socket, to the page's own origin, and the frames came on it
    assert.equal(sockets.length, 1, JSON.stringify(sockets));
    assert.equal(sockets[0].url, `wss://127.0.0.1:${httpsPort}/stream`);
    assert.ok(sockets[0].frames >= 20, `${sockets[0].frames} frames on the socket`);
    assert.equal(sockets[0].closed, false);
    // every request of the page went to the one origin
    assert.deepEqual(requests.filter((url) => !url.startsWith(`${origin}/`)), []);
    assert.deepEqual(pageErrors, []);
    // and nginx carried the upgrade: logged once the socket has closed
    await context.close();
    await waitFor(() => /"GET \/stream HTTP\/1\.1" 101 /.test(readFileSync(path.join(dir, 'access.log'), 'utf8')),
      5000, 'no "GET /stream" 101 line in nginx\'s access log');
  });

  test('a dead replica costs no failed GET or POST /ik', async () => {
    const stopped = await replicas[1].stop();
    assert.equal(stopped.code, 0, stopped.log);
    const urls = Array.from({ length: 12 }, (_, i) => `${origin}/${i % 2 ? 'clips' : 'stream-info'}`);
    // one curl, one request per URL (each URL takes its own -o)
    const gets = await curl(['-w', '%{http_code}\n', ...urls.flatMap((url) => ['-o', '/dev/null', url])]);
    assert.deepEqual(gets.trim().split('\n'), urls.map(() => '200'));
    const body = JSON.stringify({ clip: 'walk', frame: 3, start: 'LeftArm', end: 'LeftHand_end', target: [40, 120, 20] });
    const posts = await curl(['-w', '%{http_code}\n', '-H', 'Content-Type: application/json', '-d', body,
      ...Array.from({ length: 4 }, () => ['-o', '/dev/null', `${origin}/ik`]).flat()]);
    assert.deepEqual(posts.trim().split('\n'), ['200', '200', '200', '200']);
    // the dead replica was tried, and the request went on to the live one
    assert.match(readFileSync(path.join(dir, 'error.log'), 'utf8'), /Connection refused\) while connecting to upstream/);
  });
});
