/* cagebind viewer: the model with a binding's weights painted on it, the
 * cage to drag, two bindings side by side with the thesis's chapter-5
 * measures (docs/REFERENCES.md), the jobs that run. Plain script over
 * three.js r111 (THREE, THREE.OrbitControls); everything through the REST
 * API of the daemon that serves it (docs/ui.md). */
'use strict';

(function () {
  const params = new URLSearchParams(location.search);
  const TEST = params.get('test') === '1';

  /* ------------------------------------------------------------ the API */

  /* Every call goes through here. A server started with --tokens answers
   * 401: the viewer asks for a token once, keeps it for this tab
   * (sessionStorage) and sends it as a bearer token on every call. */
  const TOKEN_KEY = 'cagebind.token';
  const api = {
    headers() {
      const t = sessionStorage.getItem(TOKEN_KEY);
      return t ? { Authorization: 'Bearer ' + t } : {};
    },
    async fetch(path, opts) {
      opts = opts || {};
      const call = () =>
        fetch(path, Object.assign({}, opts, {
          headers: Object.assign({}, this.headers(), opts.headers || {}),
        }));
      const sent = this.headers().Authorization;
      let r = await call();
      if (r.status === 401) {
        /* One question for all the calls that got 401 together. */
        if (!this.asking) {
          this.asking = Promise.resolve().then(() => {
            const t = window.prompt('This cagebind server needs an API token (cagebindd token add):');
            if (t && t.trim()) sessionStorage.setItem(TOKEN_KEY, t.trim());
          });
        }
        await this.asking;
        if (this.headers().Authorization !== sent) r = await call();
      }
      if (!r.ok) {
        let detail = r.status + ' ' + r.statusText;
        try {
          const p = await r.json();
          if (p && p.detail) detail = p.detail;
        } catch (e) {
          /* not a problem document */
        }
        const err = new Error(path + ': ' + detail);
        err.status = r.status;
        throw err;
      }
      return r;
    },
    async json(path) {
      return (await this.fetch(path)).json();
    },
    async buffer(path, opts) {
      return (await this.fetch(path, opts)).arrayBuffer();
    },
    /* Every item of a paginated listing ({"KEY": [...], "next": URL}). */
    async listAll(path, key, maxPages) {
      const out = [];
      let url = path;
      for (let page = 0; url && page < (maxPages || 50); page++) {
        const o = await this.json(url);
        out.push(...(o[key] || []));
        url = o.next;
      }
      return out;
    },
  };

  /* ------------------------------------------------------------- .npy */

  /* A little-endian .npy (v1, v2 or v3) of '<f4' or '<f8', C order. */
  function parseNpy(buf) {
    const u8 = new Uint8Array(buf);
    if (u8.length < 10 || u8[0] !== 0x93 || String.fromCharCode(...u8.slice(1, 6)) !== 'NUMPY')
      throw new Error('weights: not a .npy file');
    const dv = new DataView(buf);
    const major = u8[6];
    const hlen = major === 1 ? dv.getUint16(8, true) : dv.getUint32(8, true);
    const hstart = major === 1 ? 10 : 12;
    const header = new TextDecoder('latin1').decode(u8.slice(hstart, hstart + hlen));
    const descr = /'descr':\s*'([^']+)'/.exec(header);
    const fortran = /'fortran_order':\s*(True|False)/.exec(header);
    const shape = /'shape':\s*\(([^)]*)\)/.exec(header);
    if (!descr || !fortran || !shape) throw new Error('weights: .npy header unreadable: ' + header);
    if (fortran[1] !== 'False') throw new Error('weights: Fortran order is not read');
    const dims = shape[1].split(',').map((s) => s.trim()).filter((s) => s).map(Number);
    const count = dims.reduce((a, b) => a * b, 1);
    const off = hstart + hlen;
    let data;
    if (descr[1] === '<f4') data = new Float32Array(buf.slice(off, off + 4 * count));
    else if (descr[1] === '<f8') data = new Float64Array(buf.slice(off, off + 8 * count));
    else throw new Error('weights: dtype ' + descr[1] + ' is not read');
    if (data.length !== count) throw new Error('weights: .npy is truncated');
    return { shape: dims, data };
  }

  /* (C, 3) float64 .npy of a cage, the body of the deform route. */
  function npyOfCage(v, c) {
    let h = "{'descr': '<f8', 'fortran_order': False, 'shape': (" + c + ', 3), }';
    const pad = 64 - ((10 + h.length + 1) % 64);
    h += ' '.repeat(pad % 64) + '\n';
    const buf = new ArrayBuffer(10 + h.length + 8 * 3 * c);
    const u8 = new Uint8Array(buf);
    u8.set([0x93, 78, 85, 77, 80, 89, 1, 0]);
    new DataView(buf).setUint16(8, h.length, true);
    for (let i = 0; i < h.length; i++) u8[10 + i] = h.charCodeAt(i);
    new Float64Array(buf, 10 + h.length).set(v);
    return buf;
  }

  /* ---------------------------------------------------- the computations */

  /* cb_face_normals (lib/geom/triangle.c): unit normals, zero when degenerate. */
  function faceNormals(v, tris) {
    const nt = tris.length / 3;
    const n = new Float64Array(3 * nt);
    for (let t = 0; t < nt; t++) {
      const a = 3 * tris[3 * t], b = 3 * tris[3 * t + 1], c = 3 * tris[3 * t + 2];
      const u0 = v[b] - v[a], u1 = v[b + 1] - v[a + 1], u2 = v[b + 2] - v[a + 2];
      const w0 = v[c] - v[a], w1 = v[c + 1] - v[a + 1], w2 = v[c + 2] - v[a + 2];
      let x = u1 * w2 - u2 * w1, y = u2 * w0 - u0 * w2, z = u0 * w1 - u1 * w0;
      const l = Math.sqrt(x * x + y * y + z * z);
      if (l > 0) {
        x /= l;
        y /= l;
        z /= l;
      }
      n[3 * t] = x;
      n[3 * t + 1] = y;
      n[3 * t + 2] = z;
    }
    return n;
  }

  /* cb_green_stretch (lib/coords/green.c): Lipman et al. 2008, eq. (9); a
   * degenerate rest face keeps scale 1. */
  function greenStretch(rest, def, tris) {
    const nt = tris.length / 3;
    const s = new Float64Array(nt);
    const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    for (let t = 0; t < nt; t++) {
      const f = [tris[3 * t], tris[3 * t + 1], tris[3 * t + 2]];
      const u = [], v = [], up = [], vp = [];
      for (let k = 0; k < 3; k++) {
        u[k] = rest[3 * f[1] + k] - rest[3 * f[0] + k];
        v[k] = rest[3 * f[2] + k] - rest[3 * f[0] + k];
        up[k] = def[3 * f[1] + k] - def[3 * f[0] + k];
        vp[k] = def[3 * f[2] + k] - def[3 * f[0] + k];
      }
      const n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
      const area = 0.5 * Math.sqrt(dot(n, n));
      const q = dot(up, up) * dot(v, v) - 2.0 * dot(up, vp) * dot(u, v) + dot(vp, vp) * dot(u, u);
      s[t] = area > 0 ? Math.sqrt(q > 0 ? q : 0) / (Math.sqrt(8.0) * area) : 1.0;
    }
    return s;
  }

  /* The effective cage X (K x 3) of lib/coords/deform.c: V' for the affine
   * methods; for Green V' then s_j n'_j per cage triangle, so that
   * p' = W X either way. */
  function effectiveCage(b, cageV) {
    const X = new Float64Array(3 * b.ncols);
    X.set(cageV);
    if (b.green) {
      const n = faceNormals(cageV, b.cageTris);
      const s = greenStretch(b.restCage, cageV, b.cageTris);
      for (let j = 0; j < b.npsi; j++)
        for (let d = 0; d < 3; d++) X[3 * (b.nphi + j) + d] = s[j] * n[3 * j + d];
    }
    return X;
  }

  /* p' = W X in double, W the f32 weights as downloaded. */
  function deformJS(b, cageV) {
    const X = effectiveCage(b, cageV);
    const W = b.W, K = b.ncols, N = b.npoints;
    const out = new Float64Array(3 * N);
    for (let i = 0; i < N; i++) {
      let x = 0, y = 0, z = 0;
      const r = i * K;
      for (let j = 0; j < K; j++) {
        const w = W[r + j];
        x += w * X[3 * j];
        y += w * X[3 * j + 1];
        z += w * X[3 * j + 2];
      }
      out[3 * i] = x;
      out[3 * i + 1] = y;
      out[3 * i + 2] = z;
    }
    return out;
  }

  async function deformServer(b, cageV) {
    const buf = await api.buffer(
      '/v1/bindings/' + encodeURIComponent(b.id) + '/deform?format=npy&dtype=f64',
      { method: 'POST', headers: { 'Content-Type': 'application/x-npy' }, body: npyOfCage(cageV, b.nphi) });
    const a = parseNpy(buf);
    if (a.data.length !== 3 * b.npoints) throw new Error('deform: answer has the wrong shape');
    return a.data instanceof Float64Array ? a.data : Float64Array.from(a.data);
  }

  /* Points x columns above which an edit deforms on the server rather than
   * in the page: at 50,000 points the page takes 4.6 ns a weight, the
   * deform route 20 ms plus 1.8 ns (docs/ui.md), even at 7 million. */
  const SERVER_DEFORM_WEIGHTS = 7e6;
  let forceVia = null; /* the test hook's choice: 'js', 'server' or null */

  /* Sorted unique edges (a < b) of triangles with the triangles using each,
   * as lib/geom/edges.c builds them. */
  function edgeUses(tris) {
    const nt = tris.length / 3;
    const keys = [];
    for (let t = 0; t < nt; t++)
      for (let k = 0; k < 3; k++) {
        let a = tris[3 * t + k], b = tris[3 * t + ((k + 1) % 3)];
        if (a > b) [a, b] = [b, a];
        keys.push([a, b, t]);
      }
    keys.sort((p, q) => p[0] - q[0] || p[1] - q[1] || p[2] - q[2]);
    const edges = [];
    for (let i = 0; i < keys.length; ) {
      let j = i;
      const uses = [];
      while (j < keys.length && keys[j][0] === keys[i][0] && keys[j][1] === keys[i][1]) uses.push(keys[j++][2]);
      edges.push({ a: keys[i][0], b: keys[i][1], uses });
      i = j;
    }
    return edges;
  }

  /* cb_measure (lib/geom/measure.c): area, signed volume, Gaussian
   * curvature as angle defect (pi - sum on boundary vertices), cosines of
   * the dihedral angles of edges with two triangles. */
  function measure(v, tris, edges) {
    const nv = v.length / 3, nt = tris.length / 3;
    const angles = new Float64Array(nv), used = new Uint8Array(nv), boundary = new Uint8Array(nv);
    const normals = new Float64Array(3 * nt);
    let area = 0, volume = 0;
    for (let t = 0; t < nt; t++) {
      const idx = [tris[3 * t], tris[3 * t + 1], tris[3 * t + 2]];
      const p = idx.map((i) => [v[3 * i], v[3 * i + 1], v[3 * i + 2]]);
      const e1 = sub(p[1], p[0]), e2 = sub(p[2], p[0]);
      const c = cross(e1, e2);
      const len = norm(c);
      area += 0.5 * len;
      volume += dot(p[0], cross(p[1], p[2])) / 6.0;
      for (let d = 0; d < 3; d++) normals[3 * t + d] = len > 0 ? c[d] / len : 0.0;
      for (let k = 0; k < 3; k++) {
        const u = sub(p[(k + 1) % 3], p[k]), w = sub(p[(k + 2) % 3], p[k]);
        angles[idx[k]] += Math.atan2(norm(cross(u, w)), dot(u, w));
        used[idx[k]] = 1;
      }
    }
    const dihedral = [];
    for (const e of edges) {
      if (e.uses.length === 1) boundary[e.a] = boundary[e.b] = 1;
      if (e.uses.length !== 2) continue;
      const a = 3 * e.uses[0], b = 3 * e.uses[1];
      dihedral.push(normals[a] * normals[b] + normals[a + 1] * normals[b + 1] + normals[a + 2] * normals[b + 2]);
    }
    const gauss = new Float64Array(nv);
    for (let i = 0; i < nv; i++) gauss[i] = !used[i] ? 0.0 : (boundary[i] ? Math.PI : 2 * Math.PI) - angles[i];
    let gabs = 0, dsum = 0;
    for (let i = 0; i < nv; i++) gabs += Math.abs(gauss[i]);
    for (const d of dihedral) dsum += d;
    return {
      area, volume, gauss, dihedral_cos: dihedral,
      gauss_abs_mean: nv ? gabs / nv : 0, dihedral_cos_mean: dihedral.length ? dsum / dihedral.length : 0,
    };
  }
  function sub(a, b) {
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  }
  function cross(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }
  function dot(a, b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  }
  function norm(a) {
    return Math.sqrt(dot(a, a));
  }

  /* cb_histogram_make: NaN left out, the rest clamped into [lo, hi]. The
   * ranges and bin count are cagebind measure's, shared by every panel. */
  const NBINS = 16;
  const GAUSS_RANGE = [-0.5, 0.5], DIHEDRAL_RANGE = [-1, 1];
  function histogram(values, lo, hi, nbins) {
    const counts = new Array(nbins).fill(0);
    const scale = nbins / (hi - lo);
    for (const x of values) {
      if (Number.isNaN(x)) continue;
      let b;
      if (x <= lo) b = 0;
      else if (x >= hi) b = nbins - 1;
      else {
        const f = (x - lo) * scale;
        b = f >= nbins ? nbins - 1 : Math.floor(f);
      }
      counts[b]++;
    }
    return { lo, hi, counts };
  }

  /* --------------------------------------------------------- colour map */

  /* viridis (van der Walt and Smith, matplotlib), 9 stops; perceptually
   * uniform and colour-blind safe. Negative weights: Okabe-Ito vermillion,
   * outside its hues, darker for larger magnitude. */
  const VIRIDIS = [
    [0.267, 0.005, 0.329], [0.283, 0.141, 0.458], [0.254, 0.265, 0.530], [0.207, 0.372, 0.553],
    [0.164, 0.471, 0.558], [0.128, 0.567, 0.551], [0.135, 0.659, 0.518], [0.267, 0.749, 0.441],
    [0.478, 0.821, 0.318], [0.741, 0.873, 0.150], [0.993, 0.906, 0.144],
  ];
  const NEGATIVE = [0.835, 0.369, 0.0];
  function viridis(t) {
    t = Math.min(1, Math.max(0, t));
    const x = t * (VIRIDIS.length - 1), i = Math.min(VIRIDIS.length - 2, Math.floor(x)), f = x - i;
    return [0, 1, 2].map((k) => VIRIDIS[i][k] + f * (VIRIDIS[i + 1][k] - VIRIDIS[i][k]));
  }
  function colourOf(w, lo, hi, min) {
    if (w < 0) {
      const f = min < 0 ? Math.min(1, w / min) : 1;
      return NEGATIVE.map((c) => c * (1 - 0.45 * f) + 0.45 * f * 0.35);
    }
    return viridis(hi > lo ? (w - lo) / (hi - lo) : 1);
  }
  function css(rgb) {
    return 'rgb(' + rgb.map((c) => Math.round(255 * c)).join(',') + ')';
  }

  /* ---------------------------------------------------------------- UI */

  const $ = (id) => document.getElementById(id);
  /* picked: the column painted, phi of a vertex or (Green) psi of a face;
   * panels without psi keep showing the last vertex picked. */
  const state = { panels: [], cage: null, errors: [], picked: { kind: 'phi', index: 0, phi: 0 }, edits: 0 };
  function status(text) {
    $('status').textContent = text;
  }
  function fail(e) {
    console.error(e);
    state.errors.push(String(e && e.message ? e.message : e));
    status('error: ' + (e && e.message ? e.message : e));
  }
  const short = (id) => (id ? id.replace(/^sha256:/, '').slice(0, 10) : '');
  const svgNS = 'http://www.w3.org/2000/svg';
  function el(tag, attrs, parent, text) {
    const e = tag.startsWith('svg:') ? document.createElementNS(svgNS, tag.slice(4)) : document.createElement(tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  }

  async function loadLibrary() {
    const [meshes, cages, bindings] = await Promise.all([
      api.listAll('/v1/meshes?limit=1000', 'meshes'),
      api.listAll('/v1/cages?limit=1000', 'cages'),
      api.listAll('/v1/bindings?limit=1000', 'bindings'),
    ]);
    state.library = { meshes, cages, bindings };
    $('counts').textContent = meshes.length + ' meshes, ' + cages.length + ' cages, ' + bindings.length + ' bindings';
    const sel = $('binding-select'), cmp = $('compare-select');
    for (const b of bindings) {
      const label = b.method + ' ' + short(b.id) + ' (mesh ' + short(b.mesh) + ', ' + b.points + ' points)';
      el('option', { value: b.id }, sel, label);
      el('option', { value: b.id }, cmp, label);
    }
    const open = (params.get('compare') || params.get('binding') || '').split(',');
    sel.value = open[0] || '';
    cmp.value = open[1] || '';
    const tbody = $('library-body');
    const rows = [];
    for (const m of meshes) rows.push(['mesh', m.id, m.vertices + ' vertices, ' + m.triangles + ' triangles']);
    for (const c of cages) rows.push(['cage', c.id, c.vertices + ' vertices, ' + c.triangles + ' triangles']);
    for (const b of bindings) rows.push(['binding', b.id, b.method + ', mesh ' + short(b.mesh) + ', cage ' + short(b.cage)]);
    for (const [kind, id, what] of rows) {
      const tr = el('tr', {}, tbody);
      el('td', {}, tr, kind);
      const td = el('td', {}, tr);
      if (kind === 'binding') el('a', { href: '?binding=' + encodeURIComponent(id) }, td, short(id));
      else td.textContent = short(id);
      el('td', {}, tr, what);
    }
  }

  async function loadBinding(id) {
    const meta = await api.json('/v1/bindings/' + encodeURIComponent(id));
    const [side, geom, wbuf] = await Promise.all([
      api.json('/v1/bindings/' + encodeURIComponent(id) + '/sidecar'),
      api.json('/v1/meshes/' + encodeURIComponent(meta.mesh) + '/geometry'),
      api.buffer('/v1/bindings/' + encodeURIComponent(id) + '/weights?dtype=f32'),
    ]);
    const w = parseNpy(wbuf);
    const b = {
      id, meta, method: meta.method, green: meta.method === 'green',
      npoints: meta.points, ncols: meta.columns, nphi: meta.phi, npsi: meta.psi,
      W: w.data, positions: Float64Array.from(geom.positions), tris: Uint32Array.from(geom.indices),
      restCage: Float64Array.from(side.cage.vertices.flat()), cageTris: Uint32Array.from(side.cage.triangles.flat()),
    };
    if (w.shape[0] !== b.npoints || w.shape[1] !== b.ncols)
      throw new Error('weights of ' + id + ' have shape (' + w.shape + '), expected (' + b.npoints + ', ' + b.ncols + ')');
    if (geom.vertices !== b.npoints)
      throw new Error('mesh ' + meta.mesh + ' has ' + geom.vertices + ' vertices, the binding ' + b.npoints + ' rows');
    b.edges = edgeUses(b.tris);
    b.rest = measure(b.positions, b.tris, b.edges);
    return b;
  }

  function makePanel(b, host) {
    const p = { b, deformed: b.positions, via: 'js' };
    p.root = el('section', { class: 'panel', 'data-binding': b.id }, host);
    el('h2', {}, p.root, b.method + ' — ' + short(b.id));
    p.view = el('div', { class: 'view' }, p.root);
    p.legend = el('div', { class: 'legend' }, p.root);
    p.plots = el('div', { class: 'plots' }, p.root);

    const canvas = el('canvas', {}, p.view);
    p.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    p.renderer.setPixelRatio(window.devicePixelRatio || 1);
    p.scene = new THREE.Scene();
    p.scene.background = new THREE.Color(0xf4f4f4);
    p.camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
    p.scene.add(new THREE.HemisphereLight(0xffffff, 0x666666, 0.9));
    const sun = new THREE.DirectionalLight(0xffffff, 0.5);
    sun.position.set(1, 2, 3);
    p.scene.add(sun);

    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(b.positions), 3));
    g.setAttribute('color', new THREE.BufferAttribute(new Float32Array(3 * b.npoints).fill(0.8), 3));
    g.setIndex(new THREE.BufferAttribute(b.tris, 1));
    g.computeVertexNormals();
    p.model = new THREE.Mesh(g, new THREE.MeshLambertMaterial({ vertexColors: THREE.VertexColors, side: THREE.DoubleSide }));
    p.scene.add(p.model);

    const cageEdges = edgeUses(b.cageTris);
    const eidx = new Uint32Array(2 * cageEdges.length);
    cageEdges.forEach((e, i) => {
      eidx[2 * i] = e.a;
      eidx[2 * i + 1] = e.b;
    });
    const cg = new THREE.BufferGeometry();
    cg.setAttribute('position', new THREE.BufferAttribute(new Float32Array(b.restCage), 3));
    const cl = cg.clone();
    cl.setIndex(new THREE.BufferAttribute(eidx, 1));
    cg.setIndex(new THREE.BufferAttribute(b.cageTris, 1));
    p.cageFaces = new THREE.Mesh(cg, new THREE.MeshBasicMaterial({ color: 0x3366aa, transparent: true, opacity: 0.08, side: THREE.DoubleSide, depthWrite: false }));
    p.cageLines = new THREE.LineSegments(cl, new THREE.LineBasicMaterial({ color: 0x1f3b73, transparent: true, opacity: 0.6 }));
    p.cagePoints = new THREE.Points(cl, new THREE.PointsMaterial({ color: 0x1f3b73, size: 8, sizeAttenuation: false }));
    p.scene.add(p.cageFaces, p.cageLines, p.cagePoints);
    const mark = new THREE.BufferGeometry();
    mark.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3), 3));
    p.marker = new THREE.Points(mark, new THREE.PointsMaterial({ color: 0xd55e00, size: 14, sizeAttenuation: false, depthTest: false }));
    p.marker.renderOrder = 2;
    p.scene.add(p.marker);

    const box = new THREE.Box3().setFromBufferAttribute(cg.attributes.position);
    const centre = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3()).length();
    p.camera.position.copy(centre).add(new THREE.Vector3(0.9, 0.6, 1.4).multiplyScalar(size * 0.8));
    p.camera.near = size / 100;
    p.camera.far = size * 100;
    p.camera.lookAt(centre);
    p.size = size;

    canvas.addEventListener('mousedown', (ev) => onMouseDown(p, ev));
    p.controls = new THREE.OrbitControls(p.camera, canvas);
    p.controls.target.copy(centre);
    p.controls.update();
    p.controls.addEventListener('change', () => {
      syncCameras(p);
      renderAll();
    });
    resize(p);
    return p;
  }

  function resize(p) {
    const w = p.view.clientWidth || 480, h = p.view.clientHeight || 400;
    p.renderer.setSize(w, h, false);
    p.camera.aspect = w / h;
    p.camera.updateProjectionMatrix();
  }

  let syncing = false;
  function syncCameras(src) {
    if (syncing) return;
    syncing = true;
    for (const q of state.panels)
      if (q !== src) {
        q.camera.position.copy(src.camera.position);
        q.controls.target.copy(src.controls.target);
        q.controls.update();
      }
    syncing = false;
  }

  function renderAll() {
    for (const p of state.panels) p.renderer.render(p.scene, p.camera);
  }

  /* Client coordinates of cage vertex j in panel p. */
  function vertexScreen(p, j) {
    const v = new THREE.Vector3(state.cage[3 * j], state.cage[3 * j + 1], state.cage[3 * j + 2]).project(p.camera);
    const r = p.renderer.domElement.getBoundingClientRect();
    return { x: r.left + ((v.x + 1) / 2) * r.width, y: r.top + ((1 - v.y) / 2) * r.height, z: v.z };
  }

  function nearestVertex(p, ev) {
    let best = -1, bd = 12;
    for (let j = 0; j < state.cage.length / 3; j++) {
      const s = vertexScreen(p, j);
      const d = Math.hypot(s.x - ev.clientX, s.y - ev.clientY);
      if (s.z < 1 && d < bd) {
        bd = d;
        best = j;
      }
    }
    return best;
  }

  function ndc(p, ev) {
    const r = p.renderer.domElement.getBoundingClientRect();
    return new THREE.Vector2(((ev.clientX - r.left) / r.width) * 2 - 1, -((ev.clientY - r.top) / r.height) * 2 + 1);
  }

  function onMouseDown(p, ev) {
    if (ev.button !== 0) return;
    const psi = $('green-kind').value === 'psi' && p.b.green;
    const j = nearestVertex(p, ev);
    if (j < 0) {
      /* Orbit; a click that does not move picks a cage face for psi. */
      if (!psi) return;
      const x0 = ev.clientX, y0 = ev.clientY;
      const up = (e2) => {
        document.removeEventListener('mouseup', up);
        if (Math.hypot(e2.clientX - x0, e2.clientY - y0) > 3) return;
        const rc = new THREE.Raycaster();
        rc.setFromCamera(ndc(p, e2), p.camera);
        const hit = rc.intersectObject(p.cageFaces)[0];
        if (hit) pick('psi', hit.faceIndex);
      };
      document.addEventListener('mouseup', up);
      return;
    }
    p.controls.enabled = false;
    ev.preventDefault();
    const start = new THREE.Vector3(state.cage[3 * j], state.cage[3 * j + 1], state.cage[3 * j + 2]);
    const normal = p.camera.getWorldDirection(new THREE.Vector3());
    const plane = new THREE.Plane().setFromNormalAndCoplanarPoint(normal, start);
    const rc = new THREE.Raycaster(), hit = new THREE.Vector3();
    let moved = false;
    const x0 = ev.clientX, y0 = ev.clientY;
    const move = (e2) => {
      if (!moved && Math.hypot(e2.clientX - x0, e2.clientY - y0) < 3) return;
      moved = true;
      rc.setFromCamera(ndc(p, e2), p.camera);
      if (!rc.ray.intersectPlane(plane, hit)) return;
      setCageVertex(j, [hit.x, hit.y, hit.z], false);
    };
    const up = () => {
      document.removeEventListener('mousemove', move);
      document.removeEventListener('mouseup', up);
      p.controls.enabled = true;
      if (moved) update(true);
      else pick('phi', j);
    };
    document.addEventListener('mousemove', move);
    document.addEventListener('mouseup', up);
  }

  /* Paints column phi j (a cage vertex) or psi t (a Green cage face). */
  function pick(kind, index) {
    state.picked = { kind, index, phi: kind === 'phi' ? index : state.picked.phi };
    for (const p of state.panels) paint(p);
    renderAll();
  }

  function paint(p) {
    const b = p.b;
    let kind = state.picked.kind, index = state.picked.index;
    if (kind === 'psi' && !b.green) {
      kind = 'phi';
      index = state.picked.phi;
    }
    const col = kind === 'psi' ? b.nphi + index : index;
    if (kind === 'phi' && index >= b.nphi) return;
    let min = Infinity, max = -Infinity;
    for (let i = 0; i < b.npoints; i++) {
      const w = b.W[i * b.ncols + col];
      if (w < min) min = w;
      if (w > max) max = w;
    }
    const lo = min >= 0 ? min : 0;
    const colours = p.model.geometry.attributes.color;
    let negatives = 0;
    for (let i = 0; i < b.npoints; i++) {
      const w = b.W[i * b.ncols + col];
      if (w < 0) negatives++;
      const c = colourOf(w, lo, max, min);
      colours.setXYZ(i, c[0], c[1], c[2]);
    }
    colours.needsUpdate = true;
    p.legendRange = { kind, index, column: col, min, max, negatives };
    const mp = p.marker.geometry.attributes.position;
    if (kind === 'phi') {
      mp.setXYZ(0, state.cage[3 * index], state.cage[3 * index + 1], state.cage[3 * index + 2]);
      p.marker.visible = true;
    } else {
      p.marker.visible = false;
    }
    mp.needsUpdate = true;
    drawLegend(p, lo);
  }

  function drawLegend(p, lo) {
    const L = p.legendRange;
    p.legend.textContent = '';
    const title = L.kind === 'psi' ? 'ψ of cage face ' + L.index : (p.b.green ? 'φ' : 'w') + ' of cage vertex ' + L.index;
    el('span', { class: 'legend-title' }, p.legend, title + ' (column ' + L.column + ')');
    const svg = el('svg:svg', { width: 360, height: 36, class: 'legend-bar', role: 'img', 'aria-label': 'colour legend' }, p.legend);
    const defs = el('svg:defs', {}, svg);
    const gid = 'vir-' + p.b.id.slice(7, 19);
    const grad = el('svg:linearGradient', { id: gid }, defs);
    for (let k = 0; k <= 10; k++) el('svg:stop', { offset: k * 10 + '%', 'stop-color': css(viridis(k / 10)) }, grad);
    el('svg:rect', { x: 4, y: 4, width: 28, height: 14, fill: css(NEGATIVE) }, svg);
    el('svg:text', { x: 4, y: 31, class: 'legend-min' }, svg, L.min < 0 ? '< 0 (min ' + fmt(L.min) + ')' : 'none < 0');
    el('svg:rect', { x: 120, y: 4, width: 200, height: 14, fill: 'url(#' + gid + ')' }, svg);
    el('svg:text', { x: 120, y: 31, 'text-anchor': 'middle', class: 'legend-lo' }, svg, fmt(lo));
    el('svg:text', { x: 320, y: 31, 'text-anchor': 'middle', class: 'legend-max' }, svg, fmt(L.max));
    el('span', { class: 'legend-range' }, p.legend,
      'min ' + fmt(L.min) + ', max ' + fmt(L.max) + (L.negatives ? ' — ' + L.negatives + ' points negative' : ''));
  }
  const fmt = (x) => (Math.abs(x) >= 1e-3 || x === 0 ? x.toPrecision(4) : x.toExponential(2));

  /* One cage edit: every panel deforms with the same cage. */
  function setCageVertex(j, xyz, final) {
    state.cage[3 * j] = xyz[0];
    state.cage[3 * j + 1] = xyz[1];
    state.cage[3 * j + 2] = xyz[2];
    state.edits++;
    return update(final);
  }

  let pending = null;
  async function update(final) {
    const mine = {};
    pending = mine;
    for (const p of state.panels) {
      const pos = p.cageLines.geometry.attributes.position;
      pos.array.set(state.cage);
      pos.needsUpdate = true;
      p.cageFaces.geometry.attributes.position.array.set(state.cage);
      p.cageFaces.geometry.attributes.position.needsUpdate = true;
    }
    const cage = Float64Array.from(state.cage);
    try {
      const results = await Promise.all(
        state.panels.map((p) => {
          const big = forceVia ? forceVia === 'server' : p.b.npoints * p.b.ncols > SERVER_DEFORM_WEIGHTS;
          p.via = big ? 'server' : 'js';
          return big ? deformServer(p.b, cage) : deformJS(p.b, cage);
        }));
      if (pending !== mine && !final) return;
      state.panels.forEach((p, k) => {
        p.deformed = results[k];
        p.deformedCage = cage;
        const a = p.model.geometry.attributes.position;
        a.array.set(results[k]);
        a.needsUpdate = true;
        p.model.geometry.computeVertexNormals();
        paint(p);
        if (final || p.b.npoints <= 20000) measurePanel(p);
      });
      renderAll();
    } catch (e) {
      fail(e);
    }
  }

  function measurePanel(p) {
    const m = measure(p.deformed, p.b.tris, p.b.edges);
    const r = p.b.rest;
    p.measures = {
      area: m.area, volume: m.volume, gauss_abs_mean: m.gauss_abs_mean, dihedral_cos_mean: m.dihedral_cos_mean,
      area_ratio: r.area !== 0 ? m.area / r.area : NaN, volume_ratio: r.volume !== 0 ? m.volume / r.volume : NaN,
      gauss_histogram: histogram(m.gauss, GAUSS_RANGE[0], GAUSS_RANGE[1], NBINS),
      dihedral_cos_histogram: histogram(m.dihedral_cos, DIHEDRAL_RANGE[0], DIHEDRAL_RANGE[1], NBINS),
      rest: {
        area: r.area, volume: r.volume, gauss_abs_mean: r.gauss_abs_mean, dihedral_cos_mean: r.dihedral_cos_mean,
        gauss_histogram: histogram(r.gauss, GAUSS_RANGE[0], GAUSS_RANGE[1], NBINS),
        dihedral_cos_histogram: histogram(r.dihedral_cos, DIHEDRAL_RANGE[0], DIHEDRAL_RANGE[1], NBINS),
      },
    };
    drawPlots();
  }

  /* The measures of every panel, with shared axes: the y range of a
   * histogram is the largest count over all panels, rest and deformed. */
  function drawPlots() {
    const ready = state.panels.filter((p) => p.measures);
    if (ready.length !== state.panels.length) return;
    const ymax = { gauss_histogram: 1, dihedral_cos_histogram: 1 };
    for (const p of ready)
      for (const k in ymax)
        ymax[k] = Math.max(ymax[k], ...p.measures[k].counts, ...p.measures.rest[k].counts);
    const rmax = Math.max(1.5, ...ready.map((p) => Math.max(p.measures.area_ratio, p.measures.volume_ratio) * 1.1));
    for (const p of ready) {
      const m = p.measures;
      p.plots.textContent = '';
      const t = el('table', { class: 'measures' }, p.plots);
      const hr = el('tr', {}, t);
      for (const h of ['', 'rest', 'deformed', 'ratio']) el('th', {}, hr, h);
      const row = (name, a, b, ratio, cls) => {
        const tr = el('tr', { class: cls }, t);
        el('th', {}, tr, name);
        el('td', {}, tr, a.toPrecision(7));
        el('td', {}, tr, b.toPrecision(7));
        el('td', {}, tr, ratio === null ? '' : ratio.toFixed(6));
      };
      row('surface area', m.rest.area, m.area, m.area_ratio, 'area');
      row('volume', m.rest.volume, m.volume, m.volume_ratio, 'volume');
      row('mean |Gaussian curvature| (rad)', m.rest.gauss_abs_mean, m.gauss_abs_mean, null, 'gauss');
      row('mean dihedral cosine', m.rest.dihedral_cos_mean, m.dihedral_cos_mean, null, 'dihedral');
      ratioPlot(p.plots, m, rmax);
      histPlot(p.plots, 'Gaussian curvature (angle defect)', 'rad', 'vertices', m.rest.gauss_histogram, m.gauss_histogram, ymax.gauss_histogram, 'gauss');
      histPlot(p.plots, 'dihedral angle cosine', 'cos θ, 1 = flat', 'edges', m.rest.dihedral_cos_histogram, m.dihedral_cos_histogram, ymax.dihedral_cos_histogram, 'dihedral');
    }
  }

  const REST_COLOUR = '#0072b2', DEF_COLOUR = '#e69f00'; /* Okabe-Ito */
  function ratioPlot(host, m, rmax) {
    const W = 330, H = 80, x0 = 90, x1 = W - 16;
    const svg = el('svg:svg', { width: W, height: H, class: 'plot ratio-plot', role: 'img', 'aria-label': 'area and volume ratios' }, host);
    const X = (v) => x0 + ((x1 - x0) * Math.max(0, Math.min(rmax, v))) / rmax;
    [['area ratio', m.area_ratio, 8], ['volume ratio', m.volume_ratio, 30]].forEach(([name, v, y]) => {
      el('svg:text', { x: x0 - 6, y: y + 12, 'text-anchor': 'end' }, svg, name);
      el('svg:rect', { x: x0, y, width: Math.max(0, X(v) - x0), height: 16, fill: DEF_COLOUR }, svg);
      el('svg:text', { x: Math.min(X(v), x1 - 40) + 4, y: y + 12 }, svg, Number.isFinite(v) ? v.toFixed(4) : 'n/a');
    });
    el('svg:line', { x1: X(1), x2: X(1), y1: 4, y2: 52, stroke: '#333', 'stroke-dasharray': '3,2' }, svg);
    el('svg:line', { x1: x0, x2: x1, y1: 54, y2: 54, stroke: '#333' }, svg);
    for (const v of [0, 1, rmax]) el('svg:text', { x: X(v), y: 68, 'text-anchor': 'middle', class: 'tick' }, svg, v === rmax ? v.toFixed(2) : String(v));
    el('svg:text', { x: x1, y: 78, 'text-anchor': 'end', class: 'axis' }, svg, 'deformed / rest (1 = unchanged)');
  }

  function histPlot(host, title, unit, what, rest, def, ymax, cls) {
    const W = 330, H = 186, x0 = 44, x1 = W - 10, y0 = 130, y1 = 22;
    const svg = el('svg:svg', { width: W, height: H, class: 'plot hist ' + cls, role: 'img', 'aria-label': title }, host);
    el('svg:text', { x: 4, y: 14, class: 'title' }, svg, title);
    const n = def.counts.length, bw = (x1 - x0) / n;
    const Y = (c) => y0 - ((y0 - y1) * c) / ymax;
    def.counts.forEach((c, i) => {
      el('svg:rect', { x: x0 + i * bw + 1, y: Y(c), width: bw - 2, height: y0 - Y(c), fill: DEF_COLOUR, class: 'bar' }, svg);
    });
    let d = 'M' + x0 + ',' + y0;
    rest.counts.forEach((c, i) => {
      d += ' L' + (x0 + i * bw) + ',' + Y(c) + ' L' + (x0 + (i + 1) * bw) + ',' + Y(c);
    });
    d += ' L' + x1 + ',' + y0;
    el('svg:path', { d, fill: 'none', stroke: REST_COLOUR, 'stroke-width': 2 }, svg);
    el('svg:line', { x1: x0, x2: x1, y1: y0, y2: y0, stroke: '#333' }, svg);
    el('svg:line', { x1: x0, x2: x0, y1: y0, y2: y1, stroke: '#333' }, svg);
    for (const v of [def.lo, (def.lo + def.hi) / 2, def.hi])
      el('svg:text', { x: x0 + ((x1 - x0) * (v - def.lo)) / (def.hi - def.lo), y: y0 + 13, 'text-anchor': 'middle', class: 'tick' }, svg, String(v));
    for (const c of [0, ymax]) el('svg:text', { x: x0 - 4, y: Y(c) + 4, 'text-anchor': 'end', class: 'tick' }, svg, String(c));
    el('svg:text', { x: (x0 + x1) / 2, y: y0 + 27, 'text-anchor': 'middle', class: 'axis' }, svg, unit + ' (values outside in the end bins)');
    el('svg:text', { x: 10, y: (y0 + y1) / 2, transform: 'rotate(-90 10 ' + (y0 + y1) / 2 + ')', 'text-anchor': 'middle', class: 'axis' }, svg, what);
    el('svg:rect', { x: x0, y: H - 13, width: 10, height: 10, fill: DEF_COLOUR }, svg);
    el('svg:text', { x: x0 + 14, y: H - 4 }, svg, 'deformed');
    el('svg:line', { x1: x0 + 80, x2: x0 + 92, y1: H - 8, y2: H - 8, stroke: REST_COLOUR, 'stroke-width': 2 }, svg);
    el('svg:text', { x: x0 + 96, y: H - 4 }, svg, 'rest pose');
  }

  /* ------------------------------------------------------------- jobs */

  async function pollJobs(follow) {
    const box = $('jobs');
    try {
      const jobs = await api.listAll('/v1/jobs?limit=1000', 'jobs', 20);
      const live = jobs.filter((j) => j.state === 'queued' || j.state === 'running' || j.id === follow);
      box.textContent = '';
      if (live.length) el('h2', {}, box, 'Jobs');
      for (const j of live) {
        const row = el('div', { class: 'job', 'data-job': j.id, 'data-state': j.state }, box);
        el('span', {}, row, j.method + ' ' + j.id.slice(0, 14) + ' ' + j.state);
        const f = j.progress ? j.progress.fraction : 0;
        el('progress', { max: 1, value: f }, row);
        el('span', {}, row, j.progress ? j.progress.stage + ' ' + j.progress.done + '/' + j.progress.total + ' (' + Math.round(100 * f) + '%)' : '');
        if (j.state === 'succeeded' && j.binding) el('a', { href: '?binding=' + encodeURIComponent(j.binding) }, row, 'open binding');
        if (j.state === 'failed' && j.error) el('span', { class: 'error' }, row, j.error.detail || 'failed');
        if (j.id === follow && j.state === 'succeeded' && j.binding && TEST === false) location.search = '?binding=' + encodeURIComponent(j.binding);
      }
      state.jobs = live;
      const again = live.some((j) => j.state === 'queued' || j.state === 'running');
      setTimeout(() => pollJobs(follow), again ? 500 : 3000);
    } catch (e) {
      fail(e);
    }
  }

  /* ------------------------------------------------------------- start */

  async function main() {
    const host = $('panels');
    loadLibrary().catch(fail);
    pollJobs(params.get('job'));
    let ids = [];
    if (params.get('compare')) ids = params.get('compare').split(',').filter((s) => s);
    else if (params.get('binding')) ids = [params.get('binding')];
    $('binding-select').addEventListener('change', (e) => {
      if (e.target.value) location.search = '?binding=' + encodeURIComponent(e.target.value);
    });
    $('compare-select').addEventListener('change', (e) => {
      if (e.target.value && ids[0]) location.search = '?compare=' + encodeURIComponent(ids[0]) + ',' + encodeURIComponent(e.target.value);
    });
    $('green-kind').addEventListener('change', (e) => {
      pick(e.target.value, e.target.value === 'phi' ? state.picked.phi : 0);
    });
    $('reset-cage').addEventListener('click', () => {
      if (!state.panels.length) return;
      state.cage = Float64Array.from(state.panels[0].b.restCage);
      update(true);
    });
    if (!ids.length) {
      status('choose a binding');
      state.ready = true;
      return;
    }
    if (ids.length > 4) throw new Error('compare: at most 4 bindings');
    status('loading ' + ids.length + ' binding' + (ids.length > 1 ? 's' : '') + '…');
    const bs = await Promise.all(ids.map(loadBinding));
    for (const b of bs.slice(1)) {
      if (b.meta.mesh !== bs[0].meta.mesh)
        throw new Error('compare: binding ' + b.id + ' is of mesh ' + b.meta.mesh + ', not ' + bs[0].meta.mesh);
      if (b.restCage.length !== bs[0].restCage.length || b.restCage.some((x, i) => x !== bs[0].restCage[i]))
        throw new Error('compare: binding ' + b.id + ' is bound to another cage (' + b.meta.cage + ') than ' + bs[0].id + ': one edit cannot apply to both');
    }
    host.classList.toggle('compare', bs.length > 1);
    state.cage = Float64Array.from(bs[0].restCage);
    state.panels = bs.map((b) => makePanel(b, host));
    state.panels.forEach(resize); /* each panel's width once all are placed */
    if (bs.some((b) => b.green)) $('tools').classList.add('green');
    window.addEventListener('resize', () => {
      state.panels.forEach(resize);
      renderAll();
    });
    await update(true);
    pick('phi', 0);
    status(bs.map((b) => b.method + ' ' + b.npoints + ' points, ' + b.nphi + ' cage vertices' + (b.npsi ? ', ' + b.npsi + ' faces' : '')).join(' | '));
    state.ready = true;
  }

  /* The test-mode hook (?test=1): what a browser test reads back. */
  if (TEST)
    window.__cagebind = {
      get ready() {
        return !!state.ready;
      },
      get errors() {
        return state.errors.slice();
      },
      get edits() {
        return state.edits;
      },
      cage: () => Array.from(state.cage || []),
      panels: () =>
        state.panels.map((p) => ({
          binding: p.b.id, method: p.b.method, via: p.via, legend: p.legendRange, measures: p.measures,
          plots: p.plots.querySelectorAll('svg.plot').length,
        })),
      positions: (k) => Array.from(state.panels[k].deformed),
      rendered: (k) => Array.from(state.panels[k].model.geometry.attributes.position.array),
      vertexScreen: (j, k) => vertexScreen(state.panels[k || 0], j),
      camera: (k) => {
        const p = state.panels[k || 0];
        return { position: p.camera.position.toArray(), target: p.controls.target.toArray() };
      },
      pick: (kind, index) => {
        pick(kind, index);
        return state.panels.map((p) => p.legendRange);
      },
      setCageVertex: (j, xyz) => setCageVertex(j, xyz, true).then(() => true),
      /* Times one deformation of panel k in the page and through the
       * deform route (docs/ui.md's figures). */
      timeDeform: async (k, reps) => {
        const p = state.panels[k || 0], cage = Float64Array.from(state.cage), out = {};
        let t = performance.now();
        for (let r = 0; r < reps; r++) deformJS(p.b, cage);
        out.js_ms = (performance.now() - t) / reps;
        t = performance.now();
        for (let r = 0; r < reps; r++) await deformServer(p.b, cage);
        out.server_ms = (performance.now() - t) / reps;
        return out;
      },
      jobs: () => state.jobs || [],
      deformVia: (mode) => {
        forceVia = mode === 'js' || mode === 'server' ? mode : null;
      },
    };

  main().catch((e) => {
    fail(e);
    state.ready = true;
  });
})();
