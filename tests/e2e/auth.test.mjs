// auth.test.mjs - the admin token: every state-changing route of the route
// table (src/server/http.c) refused without it or with a wrong one and
// accepted with it; no token configured means those routes are off (403);
// and a whole run of the daemon, access log on, never prints the token on
// stdout or stderr.
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { copyFileSync, mkdirSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import path from 'node:path';
import { after, describe, test } from 'node:test';
import WebSocket from 'ws';
import { bvhdBin, projectRoot, tempDir } from './helpers.mjs';
import { fetchWithTimeout, rawRequest } from './server.mjs';

const TOKEN = 'Adm1n-7c41f0d9e2b5a8';
const WALK = readFileSync(path.join(projectRoot, 'clips', 'walk.bvh'), 'utf8');
const children = new Set();
const dirs = [];
after(() => {
  for (const child of children) child.kill('SIGKILL');
  for (const dir of dirs) rmSync(dir, { recursive: true, force: true });
});

// `bvhd serve` with stdout and stderr both kept (server.mjs drops stdout):
// {base, wsPort, output(), stop()}.
async function serve({ env = {}, config = {} } = {}) {
  const dir = tempDir('bvhd-auth-');
  dirs.push(dir);
  const clipsDir = path.join(dir, 'clips');
  mkdirSync(clipsDir);
  copyFileSync(path.join(projectRoot, 'clips', 'walk.bvh'), path.join(clipsDir, 'walk.bvh'));
  const configPath = path.join(dir, 'bvhd.json');
  writeFileSync(configPath, JSON.stringify({ access_log: true, ...config }));
  const childEnv = { ...process.env, ...env };
  if (!('BVHD_ADMIN_TOKEN' in env)) delete childEnv.BVHD_ADMIN_TOKEN;
  const child = spawn(bvhdBin, ['serve', '--config', configPath, '--clips', clipsDir, '--port', '0',
    '--ws-port', '0'], { cwd: dir, env: childEnv, stdio: ['ignore', 'pipe', 'pipe'] });
  children.add(child);
  let output = '';
  child.stdout.on('data', (chunk) => { output += chunk; });
  child.stderr.on('data', (chunk) => { output += chunk; });
  const exited = new Promise((resolve) => child.once('exit', (code, signal) => {
    children.delete(child);
    resolve({ code, signal });
  }));
  const deadline = Date.now() + 20000;
  let m;
  while (!(m = output.match(/listening on http:\/\/127\.0\.0\.1:(\d+)\//))) {
    if (Date.now() > deadline || child.exitCode !== null) throw new Error(`bvhd did not start:\n${output}`);
    await new Promise((resolve) => setTimeout(resolve, 20));
  }
  const port = Number(m[1]);
  return {
    port,
    base: `http://127.0.0.1:${port}`,
    wsPort: Number(output.match(/streaming on ws:\/\/127\.0\.0\.1:(\d+)\//)[1]),
    output: () => output,
    async stop() {
      child.kill('SIGTERM');
      const timer = setTimeout(() => child.kill('SIGKILL'), 15000);
      const status = await exited;
      clearTimeout(timer);
      return { ...status, output };
    },
  };
}

// Every route of http.c's table with a method that changes state: PUT,
// DELETE, and POST except /ik (a solve, nothing stored).
function stateChangingRoutes() {
  const source = readFileSync(path.join(projectRoot, 'src', 'server', 'http.c'), 'utf8');
  const out = [];
  for (const m of source.matchAll(/\{"(\/[^"]*)",\s*([M_A-Z |]+),\s*"[^"]*",\s*ROUTE_/g)) {
    for (const method of ['PUT', 'DELETE', 'POST']) {
      if (m[2].includes(`M_${method}`) && !(method === 'POST' && m[1] === '/ik')) out.push(`${method} ${m[1]}`);
    }
  }
  return out;
}

// One request per state-changing route, named by its table row: the
// method, a URL with the clip ids filled in and a body that would succeed.
const REQUESTS = {
  'PUT /clips/*': (id) => ({ method: 'PUT', url: `/clips/${id}`, body: WALK, created: 201 }),
  'DELETE /clips/*': () => ({ method: 'DELETE', url: '/clips/gone', created: 204 }),
  'POST /clips/*/retarget': (id) => ({
    method: 'POST', url: '/clips/walk/retarget', body: JSON.stringify({ onto: 'walk', id }),
    headers: { 'Content-Type': 'application/json' }, created: 201,
  }),
};

const WRONG = [
  ['no Authorization header', undefined],
  ['a wrong token of the same length', `Bearer ${TOKEN.slice(0, -1)}x`],
  ['a prefix of the token', `Bearer ${TOKEN.slice(0, -1)}`],
  ['the token and more', `Bearer ${TOKEN}x`],
  ['an empty bearer token', 'Bearer '],
  ['the token in another scheme', `Basic ${TOKEN}`],
  ['the token without a scheme', TOKEN],
];

async function send(server, r, authorization) {
  const headers = { ...(r.headers || {}) };
  if (authorization !== undefined) headers.Authorization = authorization;
  const response = await fetchWithTimeout(`${server.base}${r.url}`, { method: r.method, headers, body: r.body });
  const text = await response.text();
  return { status: response.status, headers: response.headers, text };
}

async function clipExists(server, id) {
  const response = await fetchWithTimeout(`${server.base}/clips/${id}`);
  await response.arrayBuffer();
  return response.status === 200;
}

describe('the admin token', { concurrency: false }, () => {
  test('the route table has no state-changing route this test does not know', () => {
    const routes = stateChangingRoutes();
    assert.ok(routes.length >= 3, `parsed ${routes}`);
    assert.deepEqual(routes.filter((r) => !REQUESTS[r]), [], 'a new state-changing route needs a case here');
  });

  test('every state-changing route: refused without the token or with a wrong one, accepted with it; the token never printed', async () => {
    const server = await serve({ env: { BVHD_ADMIN_TOKEN: TOKEN } });
    // the clip DELETE removes
    const put = await send(server, REQUESTS['PUT /clips/*']('gone'), `Bearer ${TOKEN}`);
    assert.equal(put.status, 201, put.text);
    for (const route of stateChangingRoutes()) {
      const r = REQUESTS[route]('made');
      for (const [why, authorization] of WRONG) {
        const answer = await send(server, r, authorization);
        assert.equal(answer.status, 401, `${route} with ${why}: ${answer.status} ${answer.text}`);
        assert.equal(JSON.parse(answer.text).error.code, 'unauthorized', `${route} with ${why}`);
        assert.equal(answer.headers.get('www-authenticate'), 'Bearer', `${route} with ${why}`);
        assert.ok(!answer.text.includes(TOKEN), `${route} with ${why}: the answer holds the token`);
      }
      // nothing changed
      assert.equal(await clipExists(server, 'made'), false, `${route}: a refused request made a clip`);
      assert.equal(await clipExists(server, 'gone'), true, `${route}: a refused request removed a clip`);
    }
    for (const route of stateChangingRoutes()) {
      const id = `made_${route.split(' ')[0].toLowerCase()}`;
      const r = REQUESTS[route](id);
      const answer = await send(server, r, `bearer ${TOKEN}`); // the scheme in any case
      assert.equal(answer.status, r.created, `${route} with the token: ${answer.text}`);
    }
    assert.equal(await clipExists(server, 'made_put'), true);
    assert.equal(await clipExists(server, 'made_post'), true);
    assert.equal(await clipExists(server, 'gone'), false);
    // POST /ik changes nothing and needs no token
    const ik = await fetchWithTimeout(`${server.base}/ik`, {
      method: 'POST', headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify({ clip: 'walk', start: 'LeftUpLeg', end: 'LeftToeBase_end', target: [10, 10, 10] }),
    });
    assert.equal(ik.status, 200, await ik.text());
    // the token where a careless client puts it: the query (refused:
    // these routes take none) and a raw header line; a stream client too
    const query = await rawRequest(server.port, `/healthz?token=${TOKEN}`, { headers: { Authorization: `Bearer ${TOKEN}` } });
    assert.equal(query.status, 400);
    const ws = new WebSocket(`ws://127.0.0.1:${server.wsPort}/stream`, 'bvhd.v1', { headers: { Authorization: `Bearer ${TOKEN}` } });
    await new Promise((resolve, reject) => {
      ws.once('message', resolve);
      ws.once('error', reject);
    });
    ws.send(JSON.stringify({ type: 'subscribe', clip: TOKEN }));
    await new Promise((resolve) => ws.once('message', resolve));
    ws.close();
    const { code, output } = await server.stop();
    assert.equal(code, 0, output);
    assert.match(output, /uploads enabled/);
    assert.match(output, /PUT \/clips\/made_put 201/, 'the access log was on');
    assert.match(output, /PUT \/clips\/made 401/, 'the access log was on');
    assert.ok(!output.includes(TOKEN), `the token is in the daemon's output:\n${output}`);
    assert.ok(!output.includes(TOKEN.slice(0, -1)), "a prefix of the token is in the daemon's output");
  });

  test('the token from the config file: the same, and never printed', async () => {
    const server = await serve({ config: { admin_token: TOKEN } });
    const refused = await send(server, REQUESTS['PUT /clips/*']('x'), `Bearer ${TOKEN}-`);
    assert.equal(refused.status, 401);
    const accepted = await send(server, REQUESTS['PUT /clips/*']('x'), `Bearer ${TOKEN}`);
    assert.equal(accepted.status, 201, accepted.text);
    const { code, output } = await server.stop();
    assert.equal(code, 0, output);
    assert.ok(!output.includes(TOKEN), `the token is in the daemon's output:\n${output}`);
  });

  test('no token configured: every state-changing route is off (403), whatever is sent', async () => {
    const server = await serve({ config: { admin_token: '' } });
    const list = await (await fetchWithTimeout(`${server.base}/clips`)).json();
    assert.equal(list.uploads, false);
    for (const route of stateChangingRoutes()) {
      const r = REQUESTS[route]('made');
      for (const authorization of [undefined, `Bearer ${TOKEN}`, 'Bearer ']) {
        const answer = await send(server, r, authorization);
        assert.equal(answer.status, 403, `${route}: ${answer.status} ${answer.text}`);
        assert.equal(JSON.parse(answer.text).error.code, 'forbidden', route);
      }
    }
    assert.equal(await clipExists(server, 'made'), false);
    assert.equal(await clipExists(server, 'walk'), true);
    const { code, output } = await server.stop();
    assert.equal(code, 0, output);
    assert.match(output, /uploads disabled: no admin token/);
  });
});
