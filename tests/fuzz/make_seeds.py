#!/usr/bin/env python3
"""make_seeds.py - write the seed corpora of tests/fuzz/corpus/ from the tests and docs.

Run from the project root: /usr/bin/python3 tests/fuzz/make_seeds.py
Every JSON object quoted in tests/e2e/*.mjs, tests/api/*.c and docs/*.md is
taken: stream messages (a "type") seed fuzz_request's message decoder and the
sequences of fuzz_session; IK bodies ("start" and "end") seed POST /ik; the
keyframe specs of clips/ and docs/KEYFRAMES.md seed fuzz_keyframes;
config/bvhd.json seeds fuzz_config. A few hand-written sequences follow the
orders that matter (subscribe, ik, replace, ik; delete; VMC). The seeds are
committed; rerun this when the protocol grows.
"""
import glob
import hashlib
import json
import os
import re

ROOT = os.getcwd()
OUT = os.path.join(ROOT, 'tests', 'fuzz', 'corpus')


def objects(text):
    """Every balanced {...} in text that parses as a JSON object."""
    text = text.replace('\\"', '"')
    found = []
    for start in [m.start() for m in re.finditer(r'\{', text)]:
        depth = 0
        for i in range(start, min(len(text), start + 20000)):
            c = text[i]
            if c == '{':
                depth += 1
            elif c == '}':
                depth -= 1
                if depth == 0:
                    try:
                        value = json.loads(text[start:i + 1])
                    except ValueError:
                        value = None
                    if isinstance(value, dict):
                        found.append(value)
                    break
    return found


def write(name, data):
    folder = os.path.join(OUT, name)
    os.makedirs(folder, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    digest = hashlib.sha1(data).hexdigest()[:16]
    with open(os.path.join(folder, digest), 'wb') as f:
        f.write(data)


sources = (glob.glob('tests/e2e/*.mjs') + glob.glob('tests/api/*.c') + glob.glob('docs/*.md'))
messages, ik_bodies, specs = [], [], []
for path in sorted(sources):
    with open(path, encoding='utf-8', errors='replace') as f:
        for value in objects(f.read()):
            if isinstance(value.get('type'), str) and value['type'] not in (
                    'frame', 'hello', 'subscribed', 'ack', 'error', 'end', 'pong'):
                messages.append(value)
            elif 'start' in value and 'end' in value and 'target' in value:
                ik_bodies.append(value)
            elif 'joints' in value and 'fps' in value:
                specs.append(value)

compact = lambda v: json.dumps(v, separators=(',', ':'))
unique = lambda values: sorted({compact(v) for v in values})

# fuzz_request: first byte picks the decoder (0 frames, 1 pose, 2 none, 3 ik, 4 retarget, 5 message)
for q in ['from=0&to=4&step=2', 'from=3', 'to=1&from=2', 'step=0', 'from=-1', 'from=1e3',
          'from=99999999999999999999', 'step']:
    write('request', b'\x00' + q.encode())
for q in ['t=0.5', 't=1.25&loop=1', 't=-3&loop=false', 't=nan', 't=1e400', 't', 'loop=1',
          't=4073709551615.8000000000000000000000000000E0000000000000000000000000000']:
    write('request', b'\x01' + q.encode())
for q in ['', 'x=1', 'x']:
    write('request', b'\x02' + q.encode())
for body in unique(ik_bodies):
    value = json.loads(body)
    value.setdefault('clip', 'reach')
    write('request', b'\x03' + compact(value).encode())
for body in ['{"clip":"reach","start":"UpperArm","end":"Hand_end","target":[8,16,3]}',
             '{"clip":"reach","start":"Pelvis","end":"Hand_end","target":[8,16,3],"solver":"dls",'
             '"limits":[{"joint":"Forearm","max_angle":30},{"joint":"Hand","euler_min":[-1,-2,-3],'
             '"euler_max":[1,2,3]}],"pole":[0,0,10],"space":"root"}',
             '{"clip":"reach","start":"UpperArm","end":"Hand_end","target":[1,2,3],"t":0.6,"loop":true,'
             '"solver":"two_bone","iterations":5}',
             '{"clip":"reach","start":"Chest","end":"Hand_end","target":[1,2,3],"rest":true,"solver":"fabrik"}',
             '{"clip":"reach","start":"UpperArm","end":"Hand_end","target":[1,2,3],"channels":'
             '[0,11,0,0,0,0,0,0,0,0,0,0,20,0,0,0,0,0,0,0,0],"tolerance":0.01,"damping":0.5}',
             '{"clip":"reach","start":"UpperArm","end":"Hand_end","target":[1,2,3],"frame":3,"limits":"none"}']:
    write('request', b'\x03' + body.encode())
write('request', b'\x04' + b'{"onto":"walk","id":"walk2"}')
for m in unique(messages):
    write('request', b'\x05' + m.encode())

# fuzz_session: lines; clip "a" is reach (!r4: the humanoid walk), "b" is tiny
arm_ik = '{"type":"ik","start":"UpperArm","end":"Hand_end","target":[8,16,3]}'
leg_ik = '{"type":"ik","start":"LeftUpLeg","end":"LeftToeBase","target":[10,5,8],"solver":"two_bone"}'
sequences = [
    ['!h', '{"type":"subscribe","clip":"a","fps":8}', '!t', '!t', '!t125', '!t2000'],
    ['{"type":"subscribe","clip":"a","fps":30}', '!t', arm_ik, '!t', '!r1', '!t', arm_ik, '!t'],
    ['{"type":"subscribe","clip":"a"}', arm_ik, '!r2', arm_ik, '!t', '!r0', '!t', arm_ik, '!t'],
    ['{"type":"subscribe","clip":"a","format":"binary","binary_version":1}', arm_ik, '!t', '!r3', '!t'],
    ['{"type":"subscribe","clip":"a","format":"binary"}', '{"type":"pause"}', arm_ik, '!r1',
     '{"type":"seek","frame":1}', '{"type":"ik_clear"}', '!t'],
    ['{"type":"subscribe","clip":"a","loop":false}', '{"type":"pause"}', '{"type":"seek","frame":200}',
     '{"type":"resume"}', '!t', '!t', '!d', '!t', '!r0', arm_ik],
    ['{"type":"subscribe","clip":"a","live":true}', '{"type":"pause"}', arm_ik, '!t', '!r1', '!t'],
    ['!r4', '{"type":"subscribe","clip":"a"}', '{"type":"vmc","to":"127.0.0.1:39539"}', '!t', leg_ik,
     '!t', '!r0', '!t', '!r4', '!t', '{"type":"vmc","to":null}', '!t'],
    ['!r4', '{"type":"subscribe","clip":"a","speed":-2}', leg_ik, '{"type":"vmc","to":"127.0.0.1:39539"}',
     '{"type":"pause"}', '{"type":"seek","t":0.05}', '!r4', leg_ik, '!t', '!d', '!t'],
    ['{"type":"subscribe","clip":"b"}', '{"type":"subscribe","clip":"a"}', arm_ik, '!R0',
     '{"type":"subscribe","clip":"b"}', arm_ik, '!t', '!D', '!t'],
    ['{"type":"ping"}', '!b', '{"type":"speed","value":3}', '{"type":"subscribe","clip":"a"}',
     '{"type":"speed","value":-16}', '!t', '{"type":"speed","value":0}', '!t1000', '!t'],
]
for m in unique(messages):
    sequences.append(['!r4', m.replace('"walk"', '"a"'), '!t', '!r0', '!t'])
for seq in sequences:
    write('session', '\n'.join(seq) + '\n')

# fuzz_config: the default file, flags, and a few refusals
with open('config/bvhd.json', 'rb') as f:
    write('config', f.read())
for text in ['{"port": 0, "ws_port": 0, "cors_origins": ["*", "http://a"], "vmc_targets": ["127.0.0.1:39539", "[::1]:9000"]}',
             '{"prot": 8080}', '{"port": "8080"}', '{\n  "vmc_targets": ["x", "127.0.0.1:0"]\n}',
             '{"public_stream_url": "wss://example/stream", "admin_token": "s\\u00e9cret"}',
             '{"cors_origins": ["\\u0000"]}', '[]', '{"a\\"b": 1}',
             '--\nport=8080\nws_port=x\nbind=::1\nmax_upload_bytes=99999999999999999999\n']:
    write('config', text)

# fuzz_keyframes: the specs of clips/ and docs/KEYFRAMES.md
for path in glob.glob('clips/*.keys.json'):
    with open(path, 'rb') as f:
        write('keyframes', f.read())
for spec in unique(specs):
    write('keyframes', spec)
