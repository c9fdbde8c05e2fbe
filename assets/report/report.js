// needleplan report: builds the entry table from the embedded rows in one pass, sorts
// and filters it without removing rows, shows an entry's detail, and (with #selfcheck
// in the URL) checks itself and writes the results into #np-selfcheck.
(function () {
  'use strict';
  var T0 = performance.now();
  var errs = window.__npErrors || [];
  var consoleError = console.error;
  console.error = function () {
    errs.push(Array.prototype.map.call(arguments, String).join(' '));
    consoleError.apply(console, arguments);
  };
  var D = JSON.parse(document.getElementById('np-data').textContent);
  var T1 = performance.now();
  var rows = D.rows, classes = D.classes, n = rows.length;
  var tbody = document.getElementById('np-rows');
  var aside = document.getElementById('np-detail');
  var count = document.getElementById('np-count');
  var filterSel = document.getElementById('np-filter');
  var METHOD = { line: 'straight line', curve: 'single arc', rrt: 'RRT*', map: 'map search' };
  var SHORT = { line: 'line', curve: 'arc', rrt: 'RRT*', map: 'map' };
  var LABELS = {
    id: 'entry id', position: 'entry point (mm, RAS)', heading: 'initial heading (unit)',
    sulcal_depth_mm: 'sulcal depth (mm)', line_feasible: 'straight line feasible',
    line_cost: 'straight line cost', curve_feasible: 'single arc feasible',
    curve_cost: 'single arc cost', rrt_feasible: 'RRT* feasible', rrt_cost: 'RRT* cost',
    map_feasible: 'map search feasible', map_cost: 'map search cost',
    search_end: 'how the map search ended',
    end: 'how the path ends (clinical target)', tip_error_mm: 'tip to the target point (mm)',
    final_heading: 'final heading (unit)', approach_angle_deg: 'approach angle (degrees)',
    final_straight_mm: 'final straight (mm)', in_target_mm: 'final straight in the target label (mm)',
    method: 'chosen method', cost: 'cost of the best path',
    length_mm: 'length of the best path (mm)', min_dist_mm: 'minimum distance (mm)',
    placement_tolerance_mm: 'placement tolerance (mm along the cortex to the nearest entry without a path)',
    rrt_first_iteration: 'RRT* first solution (iteration)', edges_evaluated: 'edges evaluated',
    iterations_used: 'RRT* iterations run', failure: 'why no path',
    closest_goal_mm: 'closest approach to the target (mm)',
    tree_extent_mm: 'extent of the RRT* tree (mm)', start_blocked: 'entry point blocked',
    heading_blocked: 'initial heading blocked'
  };
  function esc(s) {
    return String(s).replace(/[&<>"']/g, function (c) {
      return { '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c];
    });
  }
  function fmt(v, d) {
    return (v === null || v === undefined || !isFinite(v)) ? '–' : Number(v).toFixed(d);
  }
  function minClear(r) {
    var m = null;
    (r.min_dist_mm || []).forEach(function (d) { if (d !== null && (m === null || d < m)) m = d; });
    return m;
  }
  // Sort keys, one typed array per column (NaN: no value, always last).
  var keys = {};
  function key(name, f) {
    var a = new Float64Array(n);
    for (var i = 0; i < n; i++) { var v = f(rows[i]); a[i] = (v === null || v === undefined) ? NaN : v; }
    keys[name] = a;
  }
  var MRANK = { line: 0, curve: 1, rrt: 2, map: 3 };
  key('id', function (r) { return r.id; });
  key('method', function (r) { return r.method ? MRANK[r.method] : 4; });
  key('cost', function (r) { return r.cost; });
  key('clearance', minClear);
  classes.forEach(function (c, k) { key('d' + k, function (r) { return (r.min_dist_mm || [])[k]; }); });
  key('length', function (r) { return r.length_mm; });
  key('first', function (r) { return r.rrt_first_iteration; });
  key('tolerance', function (r) { return r.placement_tolerance_mm; });
  key('depth', function (r) { return r.sulcal_depth_mm; });
  key('lar', function (r) { return (r.line_feasible ? 8 : 0) + (r.curve_feasible ? 4 : 0) + (r.rrt_feasible ? 2 : 0) + (r.map_feasible ? 1 : 0); });
  function yes(b) { return b ? '<span class="y">✓</span>' : '<span class="n">✗</span>'; }
  // One pass: every row as a string, one innerHTML assignment.
  var parts = new Array(n);
  for (var i = 0; i < n; i++) {
    var r = rows[i];
    var s = '<tr data-i="' + i + '" class="' + (r.method ? 'ok' : 'no') + '"><td>' + r.id +
      '</td><td>' + (r.method ? SHORT[r.method] || esc(r.method) : 'none') +
      '</td><td class="num">' + fmt(r.cost, 4) + '</td><td class="num">' + fmt(minClear(r), 2) + '</td>';
    for (var k = 0; k < classes.length; k++) s += '<td class="num">' + fmt((r.min_dist_mm || [])[k], 2) + '</td>';
    s += '<td class="num">' + fmt(r.length_mm, 1) + '</td><td class="num">' +
      (r.rrt_first_iteration === null || r.rrt_first_iteration === undefined ? '–' : r.rrt_first_iteration) +
      '</td><td class="num">' + fmt(r.placement_tolerance_mm, 1) +
      '</td><td class="num">' + fmt(r.sulcal_depth_mm, 1) + '</td><td class="lar">' +
      yes(r.line_feasible) + yes(r.curve_feasible) + yes(r.rrt_feasible) + yes(r.map_feasible) + '</td></tr>';
    parts[i] = s;
  }
  tbody.innerHTML = parts.join('');
  var trs = Array.prototype.slice.call(tbody.rows);
  var T2 = performance.now();

  var sortState = { key: 'id', dir: 1 };
  function sortBy(name, dir) {
    var a = keys[name];
    var idx = new Array(n);
    for (var i = 0; i < n; i++) idx[i] = i;
    idx.sort(function (x, y) {
      var u = a[x], v = a[y], un = u !== u, vn = v !== v;
      if (un || vn) return un === vn ? x - y : (un ? 1 : -1);
      return dir * (u - v) || x - y;
    });
    var frag = document.createDocumentFragment();
    for (var j = 0; j < n; j++) frag.appendChild(trs[idx[j]]);
    tbody.appendChild(frag);
    sortState = { key: name, dir: dir };
    document.querySelectorAll('#np-table th').forEach(function (th) {
      th.className = th.dataset.key === name ? (dir > 0 ? 'asc' : 'desc') : '';
    });
  }
  document.querySelector('#np-table thead').addEventListener('click', function (e) {
    var th = e.target.closest('th');
    if (!th) return;
    var k = th.dataset.key;
    sortBy(k, sortState.key === k ? -sortState.dir : 1);
  });

  function matches(r, f) {
    if (f === 'feasible') return !!r.method;
    if (f === 'infeasible') return !r.method;
    if (f === 'curved-only') return !!r.method && !r.line_feasible;
    return true;
  }
  function applyFilter(f) {
    var shown = 0;
    for (var i = 0; i < n; i++) {
      var ok = matches(rows[i], f);
      if (trs[i].hidden === ok) trs[i].hidden = !ok;
      if (ok) shown++;
    }
    count.textContent = shown + ' of ' + n + ' entries shown';
    return shown;
  }
  filterSel.addEventListener('change', function () { applyFilter(filterSel.value); });

  function kv(k, v) { return '<tr><th>' + esc(k) + '</th><td>' + v + '</td></tr>'; }
  function value(k, v) {
    if (v === null || v === undefined) return '–';
    if (k === 'min_dist_mm' && Array.isArray(v)) {
      return v.map(function (d, j) { return esc(classes[j] || ('class ' + j)) + ' ' + fmt(d, 3); }).join(', ');
    }
    if (Array.isArray(v)) return v.map(function (x) { return typeof x === 'number' ? fmt(x, 3) : esc(x); }).join(', ');
    if (typeof v === 'number') return Number.isInteger(v) ? String(v) : String(+v.toPrecision(8));
    if (typeof v === 'boolean') return v ? 'yes' : 'no';
    if (k === 'method') return esc(METHOD[v] || v);
    return esc(v);
  }
  // Every field of the row, nested objects flattened, known ones labelled.
  var ORDER = Object.keys(LABELS);
  function fields(obj, prefix) {
    var s = '';
    // Known fields in a reading order, then any others as they come.
    var ks = Object.keys(obj).sort(function (a, b) {
      var x = ORDER.indexOf(a), y = ORDER.indexOf(b);
      return (x < 0 ? 1e9 : x) - (y < 0 ? 1e9 : y);
    });
    ks.forEach(function (k) {
      var v = obj[k];
      if (v !== null && typeof v === 'object' && !Array.isArray(v)) {
        s += fields(v, (prefix ? prefix + ' / ' : '') + (LABELS[k] || k));
      } else {
        s += kv((prefix ? prefix + ' / ' : '') + (LABELS[k] || k), value(k, v));
      }
    });
    return s;
  }
  // One colour per obstacle class (RGB), shared by the needle's-eye view and the chart.
  var CLASS_RGB = [[214, 39, 40], [31, 119, 180], [255, 127, 14], [148, 103, 189], [140, 86, 75], [227, 119, 194]];
  function classColour(c) { return 'rgb(' + CLASS_RGB[c % CLASS_RGB.length].join(',') + ')'; }
  // ---- Needle's-eye view: cross-sections perpendicular to the best path, cut from the
  // embedded label volume (run-length codes: 0 outside, 1 brain, 2 target, 3 + c
  // obstacle class c) and T1, each looked up at the nearest voxel centre. ----
  var needle = (function () {
    var S = D.slices;
    if (!S) return null;
    var PX = 241, HALF = 15; // canvas pixels (odd: the centre pixel is centred on the needle), half-width in mm
    var TARGET = [44, 160, 44];
    var vols = null, cur = null;
    function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
    function add(a, b) { return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]; }
    function sc(a, k) { return [a[0] * k, a[1] * k, a[2] * k]; }
    function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
    function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
    function unit(a) { var l = Math.sqrt(dot(a, a)); return l > 0 ? sc(a, 1 / l) : a; }
    // Inverse of a column-major affine 4×4 (rotation-scale block R, translation t).
    function inverse(m) {
      var a = m[0], b = m[4], c = m[8], d = m[1], e = m[5], f = m[9], g = m[2], h = m[6], k = m[10];
      var A = e * k - f * h, B = -(d * k - f * g), C = d * h - e * g, det = a * A + b * B + c * C;
      var r = [A, -(b * k - c * h), b * f - c * e, B, a * k - c * g, -(a * f - c * d), C, -(a * h - b * g), a * e - b * d].map(function (x) { return x / det; });
      var t = [m[12], m[13], m[14]];
      return { r: r, t: [-(r[0] * t[0] + r[1] * t[1] + r[2] * t[2]), -(r[3] * t[0] + r[4] * t[1] + r[5] * t[2]), -(r[6] * t[0] + r[7] * t[1] + r[8] * t[2])] };
    }
    function volume(c, rle) {
      var d = c.dims, len = d[0] * d[1] * d[2], raw = b64(c.data, Uint8Array), data;
      if (rle) {
        data = new Uint8Array(len);
        for (var i = 0, o = 0; i < raw.length; i += 2) { data.fill(raw[i], o, o + raw[i + 1]); o += raw[i + 1]; }
      } else data = raw;
      return { d: d, data: data, inv: inverse(c.affine), m: c.affine };
    }
    // Index of the voxel nearest to world point p, or −1 outside the copy.
    function at(v, p) {
      var r = v.inv.r, t = v.inv.t;
      var i = Math.round(r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + t[0]);
      var j = Math.round(r[3] * p[0] + r[4] * p[1] + r[5] * p[2] + t[1]);
      var k = Math.round(r[6] * p[0] + r[7] * p[1] + r[8] * p[2] + t[2]);
      if (i < 0 || j < 0 || k < 0 || i >= v.d[0] || j >= v.d[1] || k >= v.d[2]) return -1;
      return i + v.d[0] * (j + v.d[1] * k);
    }
    // Trilinear value of a byte volume at world point p (0 outside the copy).
    function smooth(v, p) {
      var r = v.inv.r, t = v.inv.t, d = v.d;
      var x = r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + t[0];
      var y = r[3] * p[0] + r[4] * p[1] + r[5] * p[2] + t[1];
      var z = r[6] * p[0] + r[7] * p[1] + r[8] * p[2] + t[2];
      var i = Math.floor(x), j = Math.floor(y), k = Math.floor(z), fx = x - i, fy = y - j, fz = z - k, s = 0;
      for (var c = 0; c < 8; c++) {
        var ii = i + (c & 1), jj = j + ((c >> 1) & 1), kk = k + (c >> 2);
        if (ii < 0 || jj < 0 || kk < 0 || ii >= d[0] || jj >= d[1] || kk >= d[2]) continue;
        s += v.data[ii + d[0] * (jj + d[1] * kk)] * ((c & 1) ? fx : 1 - fx) * (((c >> 1) & 1) ? fy : 1 - fy) * ((c >> 2) ? fz : 1 - fz);
      }
      return Math.round(s);
    }
    function centre(v, idx) {
      var i = idx % v.d[0], j = Math.floor(idx / v.d[0]) % v.d[1], k = Math.floor(idx / (v.d[0] * v.d[1])), m = v.m;
      return [m[0] * i + m[4] * j + m[8] * k + m[12], m[1] * i + m[5] * j + m[9] * k + m[13], m[2] * i + m[6] * j + m[10] * k + m[14]];
    }
    // The path as arcs: start, initial heading, the unit normal towards the centre
    // (from the chord to the next arc's start), curvature, length.
    function walker(p) {
      var arcs = [], off = 0;
      p.arcs.forEach(function (a, j) {
        var g = p.geom[j], s0 = [g[0], g[1], g[2]], h = [g[3], g[4], g[5]];
        var e = j + 1 < p.geom.length ? p.geom[j + 1].slice(0, 3) : p.end;
        var ch = sub(e, s0), n = sub(ch, sc(h, dot(ch, h)));
        arcs.push({ s0: s0, h: h, n: dot(n, n) > 1e-18 ? unit(n) : [0, 0, 0], k: a[0], L: a[1], off: off });
        off += a[1];
      });
      function pose(s) {
        s = Math.min(Math.max(s, 0), off);
        var a = arcs[arcs.length - 1];
        for (var j = 0; j < arcs.length; j++) if (s <= arcs[j].off + arcs[j].L) { a = arcs[j]; break; }
        var t = s - a.off, kt = a.k * t;
        if (Math.abs(kt) < 1e-9) return { p: add(a.s0, sc(a.h, t)), t: a.h };
        return {
          p: add(add(a.s0, sc(a.h, Math.sin(kt) / a.k)), sc(a.n, (1 - Math.cos(kt)) / a.k)),
          t: unit(add(sc(a.h, Math.cos(kt)), sc(a.n, Math.sin(kt))))
        };
      }
      // A rotation-minimising frame (double reflection), carried from the entry in
      // 0.25 mm steps; its "up" starts as the projection of superior (+z, else +y).
      var STEP = 0.25, frames = [], q = pose(0), up = [0, 0, 1];
      if (Math.abs(dot(up, q.t)) > 0.95) up = [0, 1, 0];
      var r = unit(sub(up, sc(q.t, dot(up, q.t))));
      frames.push({ p: q.p, t: q.t, r: r });
      function carry(f, nq) {
        var v1 = sub(nq.p, f.p), c1 = dot(v1, v1);
        if (c1 < 1e-24) return { p: nq.p, t: nq.t, r: f.r };
        var rL = sub(f.r, sc(v1, 2 * dot(v1, f.r) / c1)), tL = sub(f.t, sc(v1, 2 * dot(v1, f.t) / c1));
        var v2 = sub(nq.t, tL), c2 = dot(v2, v2);
        var rn = c2 < 1e-24 ? rL : sub(rL, sc(v2, 2 * dot(v2, rL) / c2));
        rn = unit(sub(rn, sc(nq.t, dot(rn, nq.t))));
        return { p: nq.p, t: nq.t, r: rn };
      }
      for (var s = STEP; s < off + STEP / 2; s += STEP) frames.push(carry(frames[frames.length - 1], pose(Math.min(s, off))));
      return {
        length: off,
        frame: function (s) {
          s = Math.min(Math.max(s, 0), off);
          var j = Math.min(frames.length - 1, Math.floor(s / STEP)), f = frames[j];
          return Math.abs(s - j * STEP) < 1e-12 ? f : carry(f, pose(s));
        }
      };
    }
    function html(p) {
      var legend = S.classes.map(function (c, k) {
        return '<span style="color:' + classColour(k) + '">■</span> ' + esc(c);
      }).join(' ') + ' <span style="color:rgb(' + TARGET.join(',') + ')">■</span> target ' +
        '<span style="color:#e6c619">○</span> r<sub>c</sub> = ' + fmt(S.r_c, 2) + ' mm around the needle (●)';
      return '<h4>Needle\'s-eye view</h4><p class="hint">Cross-section perpendicular to the path at the chosen depth, ' +
        (2 * HALF) + ' mm across, seen along the needle (up: superior carried along the path). ' +
        (S.t1 ? 'T1 (trilinear) under' : 'Brain grey, outside black, under') + ' the labels (each voxel drawn as its cell).</p>' +
        '<canvas id="np-needle" width="' + PX + '" height="' + PX + '" style="border:1px solid #ccc;display:block"></canvas>' +
        '<label>depth <input type="range" id="np-depth" min="0" max="' + p.length_mm + '" step="0.5" value="0" style="width:190px"></label> ' +
        '<span id="np-depth-val"></span>' +
        (p.profile ? '<div>' + p.profile.closest.map(function (cl, c) {
          return cl ? '<button type="button" data-depth="' + cl[0] + '">closest to ' + esc(S.classes[c]) + ' (' + fmt(cl[0], 1) + ' mm)</button> ' : '';
        }).join('') + (p.finalFrom != null ? '<button type="button" data-depth="' + p.finalFrom + '">final straight starts (' + fmt(p.finalFrom, 1) + ' mm)</button>' : '') + '</div>' : '') +
        '<p class="hint">' + legend + '</p>';
    }
    function render(depth) {
      var cv = document.getElementById('np-needle');
      if (!cv || !cur) return null;
      var f = cur.frame(depth), u = cross(f.t, f.r), v = f.r; // right, up; looking along t
      var mm = 2 * HALF / PX, codes = new Uint8Array(PX * PX), grey = new Uint8Array(PX * PX);
      for (var y = 0; y < PX; y++) for (var x = 0; x < PX; x++) {
        var a = (x + 0.5) * mm - HALF, b = HALF - (y + 0.5) * mm;
        var q = [f.p[0] + a * u[0] + b * v[0], f.p[1] + a * u[1] + b * v[1], f.p[2] + a * u[2] + b * v[2]];
        var li = at(vols.labels, q), c = li < 0 ? 0 : vols.labels.data[li];
        codes[y * PX + x] = c;
        if (vols.t1) grey[y * PX + x] = smooth(vols.t1, q); else grey[y * PX + x] = c === 0 ? 25 : 185;
      }
      var ctx = cv.getContext('2d'), img = ctx.createImageData(PX, PX), px = img.data;
      for (var i = 0; i < PX * PX; i++) {
        var c = codes[i], g = grey[i], rgb = [g, g, g];
        if (c >= 2) {
          var col = c === 2 ? TARGET : CLASS_RGB[(c - 3) % CLASS_RGB.length];
          var xx = i % PX, yy = (i - xx) / PX;
          var edge = (xx > 0 && codes[i - 1] !== c) || (xx < PX - 1 && codes[i + 1] !== c) ||
            (yy > 0 && codes[i - PX] !== c) || (yy < PX - 1 && codes[i + PX] !== c);
          var w = edge ? 1 : 0.4;
          rgb = [0, 1, 2].map(function (k) { return Math.round((1 - w) * g + w * col[k]); });
        }
        px[4 * i] = rgb[0]; px[4 * i + 1] = rgb[1]; px[4 * i + 2] = rgb[2]; px[4 * i + 3] = 255;
      }
      ctx.putImageData(img, 0, 0);
      var cx = PX / 2, k = PX / (2 * HALF);
      ctx.strokeStyle = '#e6c619'; ctx.lineWidth = 1.5;
      ctx.beginPath(); ctx.arc(cx, cx, S.r_c * k, 0, 2 * Math.PI); ctx.stroke();
      ctx.fillStyle = '#fff'; ctx.strokeStyle = '#000'; ctx.lineWidth = 1;
      ctx.beginPath(); ctx.arc(cx, cx, 2.5, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      // Scale bar (5 mm) and depth, on dark boxes so they read over a bright T1.
      ctx.fillStyle = 'rgba(0,0,0,0.6)';
      ctx.fillRect(4, PX - 34, 5 * k + 12, 30); ctx.fillRect(4, 4, 112, 17);
      ctx.fillStyle = '#fff'; ctx.fillRect(10, PX - 13, 5 * k, 3);
      ctx.font = '11px sans-serif'; ctx.fillText('5 mm', 10, PX - 18);
      ctx.fillText('depth ' + depth.toFixed(1) + ' mm', 9, 16);
      // What the self-check reads: the needle's own voxel, and every obstacle pixel
      // inside the r_c circle whose voxel centre lies within r_c of the needle point
      // (none may: the planner keeps r_c from every obstacle voxel centre, D2).
      var mid = (PX - 1) / 2, inside = 0, closer = 0, hash = 0;
      for (var yy2 = 0; yy2 < PX; yy2++) for (var xx2 = 0; xx2 < PX; xx2++) {
        var j2 = yy2 * PX + xx2, c2 = codes[j2];
        hash = (hash * 31 + c2 * 7 + grey[j2]) >>> 0;
        if (c2 < 3) continue;
        var a2 = (xx2 + 0.5) * mm - HALF, b2 = HALF - (yy2 + 0.5) * mm;
        if (a2 * a2 + b2 * b2 >= S.r_c * S.r_c) continue;
        inside++;
        var q2 = [f.p[0] + a2 * u[0] + b2 * v[0], f.p[1] + a2 * u[1] + b2 * v[1], f.p[2] + a2 * u[2] + b2 * v[2]];
        var cc = centre(vols.labels, at(vols.labels, q2)), dd = sub(cc, f.p);
        if (Math.sqrt(dot(dd, dd)) < S.r_c - 1e-4) closer++; // 1e-4 mm: the page's arcs are rounded to 1e-7
      }
      var st = { depth: depth, centre_code: codes[mid * PX + mid], obstacle_px_in_circle: inside, obstacle_centres_within_rc: closer, hash: hash };
      var lab = document.getElementById('np-depth-val');
      if (lab) lab.textContent = depth.toFixed(1) + ' of ' + cur.length.toFixed(1) + ' mm';
      needle.last = st;
      return st;
    }
    function open(p) {
      if (!vols) vols = { labels: volume(S.labels, true), t1: S.t1 ? volume(S.t1, false) : null };
      cur = walker(p);
      var sl = document.getElementById('np-depth');
      if (!sl) return;
      sl.addEventListener('input', function () { render(+sl.value); });
      Array.prototype.forEach.call(document.querySelectorAll('#np-detail button[data-depth]'), function (b) {
        b.addEventListener('click', function () { sl.value = b.dataset.depth; render(+b.dataset.depth); });
      });
      render(0);
    }
    return { html: html, open: open, render: render, last: null };
  })();

  // ---- Clearance profile chart: distance to each class against depth, from the
  // embedded profile (0.01 mm steps at every 0.5 mm, exact values at the closest
  // approaches), with r_c and the curvature of each arc below. ----
  function decodeProfile(p) {
    var P = p.profile, out = [];
    for (var c = 0; c < P.d.length; c++) {
      var raw = b64(P.d[c], Uint8Array), pts = [];
      for (var i = 0; 2 * i + 1 < raw.length; i++) pts.push([i * P.step, (raw[2 * i] | (raw[2 * i + 1] << 8)) / 100]);
      (P.extra[c] || []).forEach(function (e) { pts.push([e[0], e[1]]); });
      pts.sort(function (a, b) { return a[0] - b[0]; });
      out.push(pts);
    }
    return out;
  }
  function chartHtml() {
    return '<h4>Clearance along the path</h4><canvas id="np-chart" width="360" height="230" style="display:block;cursor:crosshair"></canvas>' +
      '<p class="hint">Exact distance from the needle to the nearest voxel centre of each class every 0.5 mm of depth (dots: closest approach); dashed: r<sub>c</sub>; below: curvature of each arc. Click to show that depth in the needle\'s-eye view.</p>';
  }
  var chartState = null;
  function drawChart(p) {
    var cv = document.getElementById('np-chart');
    if (!cv) return;
    var ctx = cv.getContext('2d'), W = cv.width, H = cv.height, L = p.length_mm;
    var prof = decodeProfile(p), rc = D.slices ? D.slices.r_c : null;
    var x0 = 40, x1 = W - 12, y0 = 18, y1 = H - 78, k0 = H - 36, k1 = H - 8;
    var hi = 0;
    prof.forEach(function (pts) { pts.forEach(function (q) { hi = Math.max(hi, Math.min(q[1], 40)); }); });
    hi = Math.max(5, Math.ceil(hi / 5) * 5);
    var X = function (d) { return x0 + (x1 - x0) * d / L; }, Y = function (v) { return y1 - (y1 - y0) * Math.min(v, hi) / hi; };
    ctx.fillStyle = '#fff'; ctx.fillRect(0, 0, W, H);
    ctx.strokeStyle = '#ccc'; ctx.lineWidth = 1; ctx.fillStyle = '#555'; ctx.font = '10px sans-serif';
    for (var v = 0; v <= hi; v += 5) { ctx.beginPath(); ctx.moveTo(x0, Y(v)); ctx.lineTo(x1, Y(v)); ctx.stroke(); ctx.fillText(String(v), 22 - ctx.measureText(String(v)).width / 2, Y(v) + 3); }
    var dstep = L > 60 ? 20 : 10;
    for (var d = 0; d <= L; d += dstep) ctx.fillText(String(d), X(d) - ctx.measureText(String(d)).width / 2, y1 + 13);
    ctx.fillText('distance (mm)', 4, 10);
    ctx.fillText('depth from the entry (mm)', (x0 + x1) / 2 - 60, y1 + 26);
    if (rc !== null) { ctx.setLineDash([4, 3]); ctx.strokeStyle = '#000'; ctx.beginPath(); ctx.moveTo(x0, Y(rc)); ctx.lineTo(x1, Y(rc)); ctx.stroke(); ctx.setLineDash([]); }
    if (p.finalFrom != null) {
      // The final straight (a clinical target's lead segment), from its start to the tip.
      ctx.setLineDash([2, 2]); ctx.strokeStyle = '#2a7'; ctx.beginPath(); ctx.moveTo(X(p.finalFrom), y0); ctx.lineTo(X(p.finalFrom), y1); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle = '#2a7'; ctx.fillText('final straight', Math.min(X(p.finalFrom) + 3, x1 - 60), y0 + 10);
    }
    var mins = [];
    prof.forEach(function (pts, c) {
      ctx.strokeStyle = classColour(c); ctx.lineWidth = 1.5; ctx.beginPath();
      pts.forEach(function (q, i) { if (i) ctx.lineTo(X(q[0]), Y(q[1])); else ctx.moveTo(X(q[0]), Y(q[1])); });
      ctx.stroke();
      var m = Infinity; pts.forEach(function (q) { m = Math.min(m, q[1]); });
      mins.push(pts.length ? m : null);
      var cl = p.profile.closest[c];
      if (cl) {
        ctx.fillStyle = classColour(c); ctx.beginPath(); ctx.arc(X(cl[0]), Y(cl[1]), 3.5, 0, 2 * Math.PI); ctx.fill();
        var label = (classes[c] || 'class ' + c) + ' ' + cl[1].toFixed(2) + ' mm'; // canvas text, not HTML
        ctx.font = '10px sans-serif'; var tw = ctx.measureText(label).width;
        ctx.fillText(label, Math.min(Math.max(X(cl[0]) - tw / 2, x0), x1 - tw), Math.max(Y(cl[1]) - 6 - 11 * c, y0 + 8));
      }
    });
    // Curvature strip: each arc's κ as a bar (0 .. κ of the largest arc or 0.05).
    var kmax = 0; p.arcs.forEach(function (a) { kmax = Math.max(kmax, a[0]); });
    var off = 0;
    ctx.strokeStyle = '#ccc'; ctx.beginPath(); ctx.moveTo(x0, k1 + 0.5); ctx.lineTo(x1, k1 + 0.5); ctx.stroke();
    ctx.fillStyle = '#555'; ctx.fillText('κ', 22, k1 - 4);
    p.arcs.forEach(function (a) {
      var h = kmax > 0 ? (k1 - k0) * a[0] / kmax : 0;
      ctx.fillStyle = '#7a6fa8'; ctx.fillRect(X(off), k1 - h, Math.max(1, X(off + a[1]) - X(off) - 1), h);
      off += a[1];
    });
    var kl = kmax > 0 ? 'curvature per arc, largest ' + kmax.toFixed(4) + ' /mm' : 'curvature 0 (straight)';
    ctx.fillStyle = '#555'; ctx.fillText(kl, x1 - ctx.measureText(kl).width, k0 - 3);
    chartState = { points: prof.reduce(function (s, q) { return s + q.length; }, 0), mins: mins, X: X, L: L };
    cv.onclick = function (e) {
      var r = cv.getBoundingClientRect(), d = (e.clientX - r.left - x0) / (x1 - x0) * L;
      var sl = document.getElementById('np-depth');
      if (sl) { sl.value = String(Math.max(0, Math.min(L, d))); sl.dispatchEvent(new Event('input')); }
    };
  }

  var selected = null;
  function detail(i) {
    var r = rows[i];
    var p = D.paths[String(r.id)];
    var s = '<h3>Entry ' + r.id + ' <span class="badge ' + (r.method ? 'ok' : 'no') + '">' +
      (r.method ? 'feasible: ' + esc(METHOD[r.method] || r.method) : 'no feasible path') + '</span></h3>';
    s += '<p>at (' + r.position.map(function (x) { return fmt(x, 1); }).join(', ') + ') mm RAS</p>';
    s += '<table class="kv"><tr><th>path</th><td>feasible</td><td>cost</td></tr>';
    [['straight line', r.line_feasible, r.line_cost], ['single arc', r.curve_feasible, r.curve_cost],
      ['RRT*', r.rrt_feasible, r.rrt_cost], ['map search', r.map_feasible, r.map_cost]].forEach(function (m) {
      s += '<tr><th>' + m[0] + '</th><td>' + yes(m[1]) + '</td><td class="num">' + fmt(m[2], 6) + '</td></tr>';
    });
    s += '</table>';
    if (r.search_end) s += '<p>map search: ' + esc(r.search_end) + '</p>';
    if (p) {
      s += '<h4>Best path: ' + esc(METHOD[p.method] || p.method) + ', cost ' + fmt(p.cost, 6) +
        ', length ' + fmt(p.length_mm, 2) + ' mm, ' + p.arcs.length + ' arc' + (p.arcs.length === 1 ? '' : 's') + '</h4>';
      s += '<table class="kv arcs"><tr><th>arc</th><td>curvature (1/mm)</td><td>radius (mm)</td><td>length (mm)</td></tr>';
      p.arcs.forEach(function (a, j) {
        s += '<tr><th>' + (j + 1) + '</th><td class="num">' + fmt(a[0], 5) + '</td><td class="num">' +
          (a[0] > 0 ? fmt(1 / a[0], 1) : '∞') + '</td><td class="num">' + fmt(a[1], 2) + '</td></tr>';
      });
      s += '</table>';
      // With a clinical target: where the final straight (the lead's contacts) starts.
      p.finalFrom = r.end && r.end.final_straight_mm != null ? Math.max(0, p.length_mm - r.end.final_straight_mm) : null;
      if (r.end && r.end.final_straight_mm != null) {
        s += '<p>Final straight: ' + fmt(r.end.final_straight_mm, 1) + ' mm, from depth ' + fmt(p.finalFrom, 1) + ' mm' +
          (r.end.tip_error_mm != null ? '; tip ' + fmt(r.end.tip_error_mm, 3) + ' mm from the target point' : '') +
          '; approach angle ' + fmt(r.end.approach_angle_deg, 1) + '°' +
          (r.end.in_target_mm != null ? '; ' + fmt(r.end.in_target_mm, 1) + ' mm of the lead\'s segment in the target label' : '') + '.</p>';
      }
      if (p.profile) s += chartHtml();
      if (needle) s += needle.html(p);
    }
    s += '<h4>Why</h4><p>';
    if (!r.method) {
      s += 'No feasible path: the straight line ' + (r.line_feasible ? 'is feasible' : 'is blocked') +
        ', the single arc ' + (r.curve_feasible ? 'is feasible' : 'is infeasible (it comes within r_c of an obstacle, leaves the brain or bends more than κ_max)') +
        ', and RRT* found no path to the target' + (D.iterations ? ' in ' + D.iterations + ' iterations' : '') + '.';
      if (r.failure) s += ' Details under “why no path” below.';
    } else if (!r.line_feasible) {
      s += 'The straight line is blocked; a curved path (' + esc(METHOD[r.method] || r.method) + ') reaches the target.';
    } else {
      s += 'The straight line is feasible; the chosen path is the cheapest feasible one (' + esc(METHOD[r.method] || r.method) + ').';
    }
    s += '</p><h4>All values</h4><table class="kv">' + fields(r, '') + '</table>';
    s += '<h4>In 3D Slicer</h4><ul>';
    if (p && D.files.indexOf('best_paths.mrk.json') >= 0) s += '<li><code>best_paths.mrk.json</code>: curve <b>entry ' + r.id + '</b></li>';
    if (D.files.indexOf('cortex_map.vtk') >= 0) s += '<li><code>cortex_map.vtk</code>: vertices with <code>entry_id</code> = ' + r.id + '</li>';
    D.files.filter(function (f) { return /^map_.*\.nii\.gz$/.test(f); }).forEach(function (f) { s += '<li><code>' + esc(f) + '</code></li>'; });
    s += '<li>this entry alone: <code>needleplan plan' + (D.scenario_arg ? ' -s ' + esc(D.scenario_arg) : '') +
      ' --entry=' + r.position.join(',') + ' --heading=' + r.heading.join(',') +
      '</code> writes <code>path.json</code> and <code>path.mrk.json</code> (its RRT* uses the scenario seed, not this entry\'s, so its tree may differ)</li></ul>';
    aside.innerHTML = s;
    if (needle) needle.open(p);
    if (p && p.profile) drawChart(p);
    if (selected !== null) trs[selected].classList.remove('sel');
    trs[i].classList.add('sel');
    selected = i;
    view.selected = i;
    if (view.redraw) view.redraw();
  }

  // ---- 3-D view of the cortex map (regl, shipped inside the page) ----
  var view = { status: 'no view', selected: null, draw: null };
  function b64(str, T) {
    var bin = atob(str), u8 = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) u8[i] = bin.charCodeAt(i);
    return new T(u8.buffer);
  }
  var STOPS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  function ramp(t) {
    t = Math.min(1, Math.max(0, t)) * 4;
    var i = Math.min(3, Math.floor(t)), f = t - i;
    return [0, 1, 2].map(function (k) { return (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])) / 255; });
  }
  var GREY = [0.6, 0.6, 0.6];
  function metricColours(m) {
    var col = new Float32Array(3 * n), legend;
    if (m === 'status') {
      var S = { 3: [0.13, 0.62, 0.36], 2: [0.22, 0.45, 0.9], 1: GREY };
      for (var i = 0; i < n; i++) {
        var r = rows[i], c = S[r.line_feasible ? 3 : (r.method ? 2 : 1)];
        col.set(c, 3 * i);
      }
      legend = '<span style="color:#219e5c">●</span> straight path feasible <span style="color:#3973e6">●</span> only curved <span style="color:#999">●</span> no path';
    } else {
      var f = { cost: function (r) { return r.cost; }, clearance: minClear, tolerance: function (r) { return r.placement_tolerance_mm; }, depth: function (r) { return r.sulcal_depth_mm; } }[m];
      // The figures' rule: the 2nd–98th percentile (nearest rank) of the values, those
      // beyond it in the end colours (▸ on the legend).
      var v = new Array(n), fin = [];
      for (var j = 0; j < n; j++) {
        v[j] = f(rows[j]);
        if (v[j] !== null && v[j] !== undefined && isFinite(v[j])) fin.push(v[j]);
      }
      fin.sort(function (a, b) { return a - b; });
      var rank = function (q) { return fin[Math.min(fin.length, Math.max(1, Math.ceil(q * fin.length))) - 1]; };
      var lo = fin.length ? fin[0] : Infinity, hi = fin.length ? fin[fin.length - 1] : -Infinity;
      if (fin.length >= 2 && rank(0.98) > rank(0.02)) { lo = rank(0.02); hi = rank(0.98); }
      var under = fin.length && fin[0] < lo, over = fin.length && fin[fin.length - 1] > hi;
      for (var k = 0; k < n; k++) {
        var ok = v[k] !== null && v[k] !== undefined && isFinite(v[k]);
        var t = hi > lo ? Math.min(1, Math.max(0, (v[k] - lo) / (hi - lo))) : 0.5;
        col.set(ok ? ramp(t) : GREY, 3 * k);
      }
      legend = (isFinite(lo) ? (under ? '◂ ' : '') + fmt(lo, 3) + ' <span class="ramp"></span> ' + fmt(hi, 3) + (over ? ' ▸' : '') : 'no values') +
        ' (grey: none' + (under || over ? '; ◂ ▸: values beyond the 2nd–98th percentile, in the end colours' : '') + ')';
    }
    return { col: col, legend: legend };
  }
  function mul(a, b) {
    var o = new Float32Array(16);
    for (var c = 0; c < 4; c++) for (var r = 0; r < 4; r++) {
      var s = 0;
      for (var k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
      o[c * 4 + r] = s;
    }
    return o;
  }
  function buildView() {
    var box = document.getElementById('np-3d');
    var sel = document.getElementById('np-3d-metric');
    var legendEl = document.getElementById('np-3d-legend');
    if (!box || !window.createREGL) { view.status = 'no view'; return; }
    var tSetup = performance.now();
    var pos = [];
    for (var i = 0; i < n; i++) pos.push(rows[i].position);
    var meshPos = D.mesh ? b64(D.mesh.pos, Float32Array) : null;
    var meshIdx = D.mesh ? b64(D.mesh.idx, Uint16Array) : null;
    // Frame: the cortex if there is one, else the entries.
    var lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    function grow(x, y, z) { var p = [x, y, z]; for (var a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], p[a]); hi[a] = Math.max(hi[a], p[a]); } }
    if (meshPos) for (var q = 0; q < meshPos.length; q += 3) grow(meshPos[q], meshPos[q + 1], meshPos[q + 2]);
    else pos.forEach(function (p) { grow(p[0], p[1], p[2]); });
    if (!isFinite(lo[0])) { view.status = 'nothing to show'; return; }
    var ctr = [0, 1, 2].map(function (a) { return 0.5 * (lo[a] + hi[a]); });
    var rad = 0.5 * Math.sqrt([0, 1, 2].reduce(function (s, a) { return s + Math.pow(hi[a] - lo[a], 2); }, 0)) || 1;
    var normals = null;
    if (meshPos) {
      normals = new Float32Array(meshPos.length);
      for (var t = 0; t < meshIdx.length; t += 3) {
        var ia = 3 * meshIdx[t], ib = 3 * meshIdx[t + 1], ic = 3 * meshIdx[t + 2];
        var ux = meshPos[ib] - meshPos[ia], uy = meshPos[ib + 1] - meshPos[ia + 1], uz = meshPos[ib + 2] - meshPos[ia + 2];
        var vx = meshPos[ic] - meshPos[ia], vy = meshPos[ic + 1] - meshPos[ia + 1], vz = meshPos[ic + 2] - meshPos[ia + 2];
        var nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
        [ia, ib, ic].forEach(function (o) { normals[o] += nx; normals[o + 1] += ny; normals[o + 2] += nz; });
      }
    }
    var tRegl = performance.now();
    var canvas = document.createElement('canvas');
    var W = Math.max(320, box.clientWidth || 900), H = 520, dpr = window.devicePixelRatio || 1;
    canvas.width = Math.round(W * dpr); canvas.height = Math.round(H * dpr);
    canvas.style.width = W + 'px'; canvas.style.height = H + 'px';
    box.appendChild(canvas);
    createREGL({
      canvas: canvas,
      attributes: { antialias: true, preserveDrawingBuffer: true },
      onDone: function (err, regl) {
        if (err) {
          view.status = 'unavailable: ' + err;
          box.removeChild(canvas);
          box.innerHTML = '<p class="hint">The 3-D view needs WebGL, which this browser does not offer here (' + esc(err) + '). The figures below show the same map.</p>';
          return;
        }
        var cam = { yaw: 0, pitch: 0, zoom: 1 };
        var colours = regl.buffer(metricColours(sel.value).col);
        legendEl.innerHTML = metricColours(sel.value).legend;
        var points = regl.buffer(new Float32Array([].concat.apply([], pos)));
        var drawMesh = meshPos ? regl({
          vert: 'precision mediump float; attribute vec3 position, normal; uniform mat4 proj, view; varying vec3 nrm;' +
            'void main() { nrm = normal; gl_Position = proj * view * vec4(position, 1.0); }',
          frag: 'precision mediump float; uniform vec3 light; varying vec3 nrm;' +
            'void main() { float s = 0.3 + 0.7 * abs(dot(normalize(nrm), light)); gl_FragColor = vec4(vec3(0.86, 0.83, 0.78) * s, 1.0); }',
          attributes: { position: meshPos, normal: normals },
          elements: meshIdx,
          uniforms: { proj: regl.prop('proj'), view: regl.prop('view'), light: regl.prop('light') }
        }) : null;
        var drawPoints = regl({
          vert: 'precision mediump float; attribute vec3 position, color; uniform mat4 proj, view; uniform float size; varying vec3 c;' +
            'void main() { c = color; gl_PointSize = size; gl_Position = proj * view * vec4(position, 1.0); gl_Position.z -= 0.004 * gl_Position.w; }',
          frag: 'precision mediump float; uniform vec3 tint; uniform float useTint; varying vec3 c;' +
            'void main() { vec2 d = gl_PointCoord - 0.5; if (dot(d, d) > 0.25) discard; gl_FragColor = vec4(mix(c, tint, useTint), 1.0); }',
          attributes: { position: regl.prop('points'), color: regl.prop('colors') },
          uniforms: { proj: regl.prop('proj'), view: regl.prop('view'), size: regl.prop('size'), tint: regl.prop('tint'), useTint: regl.prop('useTint') },
          count: regl.prop('count'),
          offset: regl.prop('offset'),
          primitive: 'points'
        });
        function matrices() {
          var cy = Math.cos(cam.yaw), sy = Math.sin(cam.yaw), cp = Math.cos(cam.pitch), sp = Math.sin(cam.pitch);
          // Base: a left lateral view (eye x = −y, eye y = z, eye z = −x), then yaw and pitch.
          var B = new Float32Array([0, 0, -1, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 1]);
          var Ry = new Float32Array([cy, 0, -sy, 0, 0, 1, 0, 0, sy, 0, cy, 0, 0, 0, 0, 1]);
          var Rx = new Float32Array([1, 0, 0, 0, 0, cp, sp, 0, 0, -sp, cp, 0, 0, 0, 0, 1]);
          var R = mul(Rx, mul(Ry, B));
          var dist = 1.75 * rad * cam.zoom;
          var T = new Float32Array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, -ctr[0], -ctr[1], -ctr[2], 1]);
          var E = new Float32Array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, -dist, 1]);
          var V = mul(E, mul(R, T));
          var f = 1 / Math.tan(0.4), near = Math.max(0.1, dist - 2 * rad), far = dist + 2 * rad, asp = W / H;
          var P = new Float32Array([f / asp, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / (near - far), -1, 0, 0, 2 * far * near / (near - far), 0]);
          // The light comes from the eye: eye +z in world coordinates.
          return { proj: P, view: V, light: [R[2], R[6], R[10]] };
        }
        var pending = false;
        function draw() {
          pending = false;
          regl.poll();
          regl.clear({ color: [1, 1, 1, 1], depth: 1 });
          var m = matrices();
          if (drawMesh) drawMesh(m);
          var base = { proj: m.proj, view: m.view, points: points, colors: colours, tint: [1, 1, 1], useTint: 0, offset: 0 };
          drawPoints(Object.assign({}, base, { size: 5 * dpr, count: n }));
          if (view.selected !== null) {
            drawPoints(Object.assign({}, base, { size: 16 * dpr, count: 1, offset: view.selected, useTint: 1, tint: [0.85, 0.1, 0.1] }));
            drawPoints(Object.assign({}, base, { size: 8 * dpr, count: 1, offset: view.selected }));
          }
        }
        function redraw() { if (!pending) { pending = true; requestAnimationFrame(draw); } }
        view.draw = draw;
        view.redraw = redraw;
        sel.addEventListener('change', function () {
          var mc = metricColours(sel.value);
          colours.subdata(mc.col);
          legendEl.innerHTML = mc.legend;
          redraw();
        });
        var drag = null;
        canvas.addEventListener('mousedown', function (e) { drag = [e.clientX, e.clientY]; e.preventDefault(); });
        window.addEventListener('mouseup', function () { drag = null; });
        window.addEventListener('mousemove', function (e) {
          if (!drag) return;
          cam.yaw += (e.clientX - drag[0]) * 0.01;
          cam.pitch = Math.max(-1.5, Math.min(1.5, cam.pitch + (e.clientY - drag[1]) * 0.01));
          drag = [e.clientX, e.clientY];
          redraw();
        });
        canvas.addEventListener('wheel', function (e) {
          cam.zoom = Math.max(0.3, Math.min(3, cam.zoom * Math.exp(e.deltaY * 0.001)));
          e.preventDefault();
          redraw();
        }, { passive: false });
        var tDraw = performance.now();
        draw();
        view.ms = { setup: +(tRegl - tSetup).toFixed(1), gl: +(tDraw - tRegl).toFixed(1), first_draw: +(performance.now() - tDraw).toFixed(1) };
        view.status = 'drawn';
        view.read = function () {
          draw();
          var px = regl.read(), other = 0;
          for (var p = 0; p < px.length; p += 4) if (px[p] < 235 || px[p + 1] < 235 || px[p + 2] < 235) other++;
          return other / (px.length / 4);
        };
      }
    });
  }
  tbody.addEventListener('click', function (e) {
    var tr = e.target.closest('tr');
    if (tr) detail(+tr.dataset.i);
  });
  applyFilter(filterSel.value);
  sortBy('id', 1);
  var T3 = performance.now();
  document.documentElement.dataset.readyMs = T3.toFixed(1);
  try { buildView(); } catch (e) { view.status = 'failed: ' + e; errs.push('3-D view: ' + e); }
  var T4 = performance.now();

  // URL hash parameters: #sort=KEY[&desc], #entry=ID (opens its detail) [&depth=MM (its
  // needle's-eye view at that depth)], #selfcheck [&images (the viewer's canvases)].
  var params = {};
  location.hash.slice(1).split('&').forEach(function (kv) {
    if (!kv) return;
    var p = kv.split('=');
    params[p[0]] = p.length > 1 ? decodeURIComponent(p[1]) : true;
  });
  var byId = {};
  for (var q = 0; q < n; q++) byId[rows[q].id] = q;
  if (params.sort && keys[params.sort]) sortBy(params.sort, params.desc ? -1 : 1);
  if (params.entry !== undefined && byId[+params.entry] !== undefined) {
    var at = byId[+params.entry], wrap = tbody.closest('.tablewrap');
    detail(at);
    var sl = document.getElementById('np-depth');
    if (sl && params.depth !== undefined) { sl.value = String(+params.depth); sl.dispatchEvent(new Event('input')); sl.scrollIntoView({ block: 'center' }); }
    // Bring the selected row into the table's view (not the page's).
    wrap.scrollTop = Math.max(0, trs[at].offsetTop - wrap.clientHeight / 3);
  }
  // The viewer on the feasible entry whose best path passes closest to an obstacle:
  // every 0.5 mm the needle's voxel is free, no obstacle voxel centre lies within r_c
  // of the needle, and the slider redraws the slice.
  function needleCheck() {
    var best = -1, bc = Infinity;
    for (var i = 0; i < n; i++) { var c = minClear(rows[i]); if (rows[i].method && c !== null && c < bc) { bc = c; best = i; } }
    if (best < 0) return { entry: null };
    detail(best);
    var sl = document.getElementById('np-depth'), cv = document.getElementById('np-needle');
    var res = { entry: rows[best].id, clearance: bc, t1: !!D.slices.t1, slices: 0, centre_not_free: 0, obstacle_centres_within_rc: 0, obstacle_px_in_circle: 0 };
    var L = +sl.max;
    for (var d = 0; d <= L + 1e-9; d += 0.5) {
      var st = needle.render(d);
      res.slices++;
      if (st.centre_code !== 1 && st.centre_code !== 2) res.centre_not_free++;
      res.obstacle_centres_within_rc += st.obstacle_centres_within_rc;
      res.obstacle_px_in_circle += st.obstacle_px_in_circle;
    }
    // The slider: two depths, two different slices, and the label follows.
    sl.value = '0'; sl.dispatchEvent(new Event('input'));
    var h0 = needle.last.hash, l0 = document.getElementById('np-depth-val').textContent;
    sl.value = String(Math.round(L)); sl.dispatchEvent(new Event('input'));
    res.slider_moves = needle.last.hash !== h0 && document.getElementById('np-depth-val').textContent !== l0 && needle.last.depth > 0;
    // Not blank: many colours, and most pixels off the background.
    var px = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data, seen = {}, lit = 0;
    for (var k = 0; k < px.length; k += 4) { seen[px[k] + ',' + px[k + 1] + ',' + px[k + 2]] = 1; if (px[k] + px[k + 1] + px[k + 2] > 60) lit++; }
    res.colours = Object.keys(seen).length;
    // The chart of the same path: its minimum per class is the reported clearance.
    if (chartState) {
      res.chart_points = chartState.points;
      res.chart_min_error = 0;
      chartState.mins.forEach(function (m, c) {
        var want = (rows[best].min_dist_mm || [])[c];
        if (m !== null && want !== null && want !== undefined) res.chart_min_error = Math.max(res.chart_min_error, Math.abs(m - want));
      });
    }
    res.lit_fraction = +(lit / (px.length / 4)).toFixed(3);
    // #selfcheck&images: the two canvases as PNG data URLs, to look at.
    if (params.images) {
      var ch = document.getElementById('np-chart');
      res.images = { needle: cv.toDataURL('image/png'), chart: ch ? ch.toDataURL('image/png') : null };
    }
    return res;
  }
  if (params.selfcheck) {
    var out = { entries: n, tr_in_table: tbody.querySelectorAll('tr').length };
    sortBy('cost', 1);
    var costCol = 2, prev = -Infinity, asc = true, finite = 0, seenDash = false;
    Array.prototype.forEach.call(tbody.rows, function (tr) {
      var t = tr.cells[costCol].textContent;
      if (t === '–') { seenDash = true; return; }
      var v = parseFloat(t);
      if (seenDash || !(v >= prev)) asc = false;
      prev = v; finite++;
    });
    out.cost_ascending = asc;
    out.costs_checked = finite;
    // Sorted by tolerance, largest first: the top row holds the largest tolerance.
    sortBy('tolerance', -1);
    var tolMax = null;
    rows.forEach(function (r) { var t = r.placement_tolerance_mm; if (t !== null && t !== undefined && (tolMax === null || t > tolMax)) tolMax = t; });
    var top = n > 0 ? rows[+tbody.rows[0].dataset.i].placement_tolerance_mm : null;
    out.tolerance_max = tolMax;
    out.tolerance_top_row = top === undefined ? null : top;
    out.feasible_expected = rows.filter(function (r) { return !!r.method; }).length;
    applyFilter('feasible');
    out.feasible_shown = tbody.querySelectorAll('tr:not([hidden])').length;
    applyFilter('infeasible');
    out.infeasible_shown = tbody.querySelectorAll('tr:not([hidden])').length;
    applyFilter('all');
    out.tr_after_filters = tbody.querySelectorAll('tr').length;
    if (n > 0) {
      detail(+tbody.rows[0].dataset.i);
      out.detail_ok = aside.textContent.indexOf('Entry ' + rows[+tbody.rows[0].dataset.i].id) >= 0;
    }
    sortBy('id', 1);
    if (needle) out.needle = needleCheck();
    out.view3d = view.status;
    out.view3d_ms = view.ms;
    if (view.read) out.view3d_nonblank = +view.read().toFixed(3);
    out.timing_ms = { script_start: +T0.toFixed(1), parse: +(T1 - T0).toFixed(1), build: +(T2 - T1).toFixed(1), ready: +T3.toFixed(1), view3d: +(T4 - T3).toFixed(1) };
    out.errors = errs.slice();
    var pre = document.getElementById('np-selfcheck');
    pre.textContent = JSON.stringify(out);
  }
  if (errs.length) {
    var pe = document.getElementById('np-errors');
    pe.textContent = 'errors: ' + errs.join('\n');
    pe.hidden = false;
  }
})();
