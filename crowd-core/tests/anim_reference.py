# Independent glTF 2.0 skinning reference (pure Python, no dependencies), to check `crowd pose`
# against an implementation that shares no code with crowd: positions of every skinned primitive's
# vertices (file order, primitives in order) at playback time t of animation `anim`, LBS as the
# spec defines it (joint global * inverse bind, the mesh node's transform ignored).
#
#   crowd pose FILE --clip NAME --time T --json > posed.json
#   python3 crowd-core/tests/anim_reference.py FILE ANIM_INDEX T posed.json
#
# prints the worst distance between crowd's vertices and the file's (matched by `source_index`).
# Not run by CI (no Python there); crowd-cpu/SKINNING.md lists what it gave on the fixtures.
import json, struct, sys, base64, math, os

def load(path):
    data = open(path, 'rb').read()
    if data[:4] == b'glTF':
        off = 12; js = None; bins = None
        while off < len(data):
            ln, typ = struct.unpack_from('<II', data, off); off += 8
            chunk = data[off:off+ln]; off += ln
            if typ == 0x4E4F534A: js = json.loads(chunk)
            elif typ == 0x004E4942: bins = chunk
        buffers = [bins]
    else:
        js = json.loads(data)
        buffers = []
        for b in js['buffers']:
            uri = b['uri']
            if uri.startswith('data:'):
                buffers.append(base64.b64decode(uri.split(',', 1)[1]))
            else:
                buffers.append(open(os.path.join(os.path.dirname(path), uri), 'rb').read())
    return js, buffers

CT = {5126: ('f', 4), 5123: ('H', 2), 5121: ('B', 1), 5125: ('I', 4), 5122: ('h', 2), 5120: ('b', 1)}
NC = {'SCALAR': 1, 'VEC2': 2, 'VEC3': 3, 'VEC4': 4, 'MAT4': 16}

def accessor(js, bufs, i):
    a = js['accessors'][i]
    fmt, size = CT[a['componentType']]
    n = NC[a['type']]
    bv = js['bufferViews'][a['bufferView']]
    buf = bufs[bv.get('buffer', 0)]
    base = bv.get('byteOffset', 0) + a.get('byteOffset', 0)
    stride = bv.get('byteStride', size * n)
    out = []
    for k in range(a['count']):
        vals = list(struct.unpack_from('<' + fmt * n, buf, base + k * stride))
        if a.get('normalized'):
            mx = {'B': 255.0, 'H': 65535.0, 'b': 127.0, 'h': 32767.0}[fmt]
            vals = [max(v / mx, -1.0) for v in vals]
        out.append(vals)
    return out

def mat_mul(a, b):  # column-major 16 lists
    r = [0.0] * 16
    for c in range(4):
        for rr in range(4):
            r[c*4+rr] = sum(a[k*4+rr] * b[c*4+k] for k in range(4))
    return r

def trs(t, q, s):
    x, y, z, w = q
    n = math.sqrt(x*x+y*y+z*z+w*w); x, y, z, w = x/n, y/n, z/n, w/n
    r = [1-2*(y*y+z*z), 2*(x*y+z*w), 2*(x*z-y*w), 0,
         2*(x*y-z*w), 1-2*(x*x+z*z), 2*(y*z+x*w), 0,
         2*(x*z+y*w), 2*(y*z-x*w), 1-2*(x*x+y*y), 0,
         0, 0, 0, 1]
    for c in range(3):
        for rr in range(3):
            r[c*4+rr] *= s[c]
    r[12], r[13], r[14] = t
    return r

def slerp(a, b, s):
    na = math.sqrt(sum(x*x for x in a)); nb = math.sqrt(sum(x*x for x in b))
    a = [x/na for x in a]; b = [x/nb for x in b]
    d = sum(x*y for x, y in zip(a, b))
    if d < 0: b = [-x for x in b]; d = -d
    if d > 1 - 1e-15:
        r = [x + (y-x)*s for x, y in zip(a, b)]
    else:
        th = math.acos(min(d, 1.0)); st = math.sin(th)
        r = [x*math.sin((1-s)*th)/st + y*math.sin(s*th)/st for x, y in zip(a, b)]
    n = math.sqrt(sum(x*x for x in r)); return [x/n for x in r]

def sample(times, vals, interp, t, rot):
    n = len(times)
    cubic = interp == 'CUBICSPLINE'
    val = (lambda k: vals[3*k+1]) if cubic else (lambda k: vals[k])
    if t <= times[0]: return val(0)
    if t >= times[-1]: return val(n-1)
    k = max(i for i in range(n) if times[i] <= t)
    t0, t1 = times[k], times[k+1]; dt = t1 - t0; s = (t - t0) / dt
    if interp == 'STEP': return val(k)
    if interp == 'LINEAR':
        return slerp(val(k), val(k+1), s) if rot else [x + (y-x)*s for x, y in zip(val(k), val(k+1))]
    b = vals[3*k+2]; a = vals[3*(k+1)]
    s2, s3 = s*s, s*s*s
    r = [(2*s3-3*s2+1)*p0 + (s3-2*s2+s)*dt*m0 + (-2*s3+3*s2)*p1 + (s3-s2)*dt*m1
         for p0, m0, p1, m1 in zip(val(k), b, val(k+1), a)]
    if rot:
        n = math.sqrt(sum(x*x for x in r)); r = [x/n for x in r]
    return r

def pose(path, anim_index, t):
    js, bufs = load(path)
    nodes = js['nodes']
    local = {}
    for i, nd in enumerate(nodes):
        local[i] = (list(nd.get('translation', [0, 0, 0])), list(nd.get('rotation', [0, 0, 0, 1])),
                    list(nd.get('scale', [1, 1, 1])), nd.get('matrix'))
    if anim_index is not None and js.get('animations'):
        an = js['animations'][anim_index]
        dur = max(accessor(js, bufs, s['input'])[-1][0] for s in an['samplers'])
        tt = t % dur if dur > 0 else 0.0
        for ch in an['channels']:
            tgt = ch['target']; path_ = tgt['path']
            if path_ not in ('translation', 'rotation', 'scale') or 'node' not in tgt: continue
            smp = an['samplers'][ch['sampler']]
            times = [v[0] for v in accessor(js, bufs, smp['input'])]
            vals = accessor(js, bufs, smp['output'])
            v = sample(times, vals, smp.get('interpolation', 'LINEAR'), tt, path_ == 'rotation')
            T, R, S, M = local[tgt['node']]
            if path_ == 'translation': T = v
            elif path_ == 'rotation': R = v
            else: S = v
            local[tgt['node']] = (T, R, S, None)
    parent = {}
    for i, nd in enumerate(nodes):
        for c in nd.get('children', []): parent[c] = i
    cache = {}
    def glob(i):
        if i in cache: return cache[i]
        T, R, S, M = local[i]
        l = M if M is not None else trs(T, R, S)
        g = mat_mul(glob(parent[i]), l) if i in parent else l
        cache[i] = g; return g
    out = []
    scene = js['scenes'][js.get('scene', 0)]
    order = []
    def walk(i):
        order.append(i)
        for c in nodes[i].get('children', []): walk(c)
    for r in scene['nodes']: walk(r)
    for i in order:
        nd = nodes[i]
        if 'mesh' not in nd or 'skin' not in nd: continue
        skin = js['skins'][nd['skin']]
        joints = skin['joints']
        ibm = accessor(js, bufs, skin['inverseBindMatrices']) if 'inverseBindMatrices' in skin else [[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1]] * len(joints)
        jm = [mat_mul(glob(j), ibm[k]) for k, j in enumerate(joints)]
        for prim in js['meshes'][nd['mesh']]['primitives']:
            a = prim['attributes']
            P = accessor(js, bufs, a['POSITION']); J = accessor(js, bufs, a['JOINTS_0']); W = accessor(js, bufs, a['WEIGHTS_0'])
            for p, j, w in zip(P, J, W):
                sw = sum(w); w = [x / sw for x in w] if sw > 0 else w
                q = [0.0, 0.0, 0.0]
                for jj, ww in zip(j, w):
                    if ww == 0: continue
                    m = jm[jj]
                    for r in range(3):
                        q[r] += ww * (m[r]*p[0] + m[4+r]*p[1] + m[8+r]*p[2] + m[12+r])
                out.append(q)
    return out

if __name__ == '__main__':
    path, anim, t, crowd_json = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    ref = pose(path, anim, t)
    got = json.load(open(crowd_json))
    worst = 0.0; h = 0.0
    lo = [min(p[k] for p in ref) for k in range(3)]; hi = [max(p[k] for p in ref) for k in range(3)]
    h = max(b - a for a, b in zip(lo, hi))
    for i, p in enumerate(got['positions']):
        r = ref[got['source_index'][i]]
        worst = max(worst, math.dist(p, r))
    print(f"{os.path.basename(path)} anim {anim} t={t}: {len(got['positions'])} crowd vertices vs {len(ref)} file vertices, worst {worst:.3e} ({worst/h:.2e} of height {h:.3f})")
