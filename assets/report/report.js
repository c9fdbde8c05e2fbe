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
  var METHOD = { line: 'straight line', curve: 'single arc', rrt: 'RRT*' };
  var LABELS = {
    id: 'entry id', position: 'entry point (mm, RAS)', heading: 'initial heading (unit)',
    sulcal_depth_mm: 'sulcal depth (mm)', line_feasible: 'straight line feasible',
    line_cost: 'straight line cost', curve_feasible: 'single arc feasible',
    curve_cost: 'single arc cost', rrt_feasible: 'RRT* feasible', rrt_cost: 'RRT* cost',
    method: 'chosen method', cost: 'cost of the best path',
    length_mm: 'length of the best path (mm)', min_dist_mm: 'minimum distance (mm)',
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
  var MRANK = { line: 0, curve: 1, rrt: 2 };
  key('id', function (r) { return r.id; });
  key('method', function (r) { return r.method ? MRANK[r.method] : 3; });
  key('cost', function (r) { return r.cost; });
  key('clearance', minClear);
  classes.forEach(function (c, k) { key('d' + k, function (r) { return (r.min_dist_mm || [])[k]; }); });
  key('length', function (r) { return r.length_mm; });
  key('first', function (r) { return r.rrt_first_iteration; });
  key('depth', function (r) { return r.sulcal_depth_mm; });
  key('lar', function (r) { return (r.line_feasible ? 4 : 0) + (r.curve_feasible ? 2 : 0) + (r.rrt_feasible ? 1 : 0); });
  function yes(b) { return b ? '<span class="y">✓</span>' : '<span class="n">✗</span>'; }
  // One pass: every row as a string, one innerHTML assignment.
  var parts = new Array(n);
  for (var i = 0; i < n; i++) {
    var r = rows[i];
    var s = '<tr data-i="' + i + '" class="' + (r.method ? 'ok' : 'no') + '"><td>' + r.id +
      '</td><td>' + (r.method ? METHOD[r.method] || esc(r.method) : 'none') +
      '</td><td class="num">' + fmt(r.cost, 4) + '</td><td class="num">' + fmt(minClear(r), 2) + '</td>';
    for (var k = 0; k < classes.length; k++) s += '<td class="num">' + fmt((r.min_dist_mm || [])[k], 2) + '</td>';
    s += '<td class="num">' + fmt(r.length_mm, 1) + '</td><td class="num">' +
      (r.rrt_first_iteration === null || r.rrt_first_iteration === undefined ? '–' : r.rrt_first_iteration) +
      '</td><td class="num">' + fmt(r.sulcal_depth_mm, 1) + '</td><td class="lar">' +
      yes(r.line_feasible) + yes(r.curve_feasible) + yes(r.rrt_feasible) + '</td></tr>';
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
  function fields(obj, prefix) {
    var s = '';
    Object.keys(obj).forEach(function (k) {
      var v = obj[k];
      if (v !== null && typeof v === 'object' && !Array.isArray(v)) {
        s += fields(v, (prefix ? prefix + ' / ' : '') + (LABELS[k] || k));
      } else {
        s += kv((prefix ? prefix + ' / ' : '') + (LABELS[k] || k), value(k, v));
      }
    });
    return s;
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
      ['RRT*', r.rrt_feasible, r.rrt_cost]].forEach(function (m) {
      s += '<tr><th>' + m[0] + '</th><td>' + yes(m[1]) + '</td><td class="num">' + fmt(m[2], 6) + '</td></tr>';
    });
    s += '</table>';
    if (p) {
      s += '<h4>Best path: ' + esc(METHOD[p.method] || p.method) + ', cost ' + fmt(p.cost, 6) +
        ', length ' + fmt(p.length_mm, 2) + ' mm, ' + p.arcs.length + ' arc' + (p.arcs.length === 1 ? '' : 's') + '</h4>';
      s += '<table class="kv arcs"><tr><th>arc</th><td>curvature (1/mm)</td><td>radius (mm)</td><td>length (mm)</td></tr>';
      p.arcs.forEach(function (a, j) {
        s += '<tr><th>' + (j + 1) + '</th><td class="num">' + fmt(a[0], 5) + '</td><td class="num">' +
          (a[0] > 0 ? fmt(1 / a[0], 1) : '∞') + '</td><td class="num">' + fmt(a[1], 2) + '</td></tr>';
      });
      s += '</table>';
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
    if (selected !== null) trs[selected].classList.remove('sel');
    trs[i].classList.add('sel');
    selected = i;
  }
  tbody.addEventListener('click', function (e) {
    var tr = e.target.closest('tr');
    if (tr) detail(+tr.dataset.i);
  });
  applyFilter(filterSel.value);
  sortBy('id', 1);
  var T3 = performance.now();
  document.documentElement.dataset.readyMs = T3.toFixed(1);

  var h = location.hash;
  var byId = {};
  for (var q = 0; q < n; q++) byId[rows[q].id] = q;
  if (h.indexOf('#entry=') === 0 && byId[+h.slice(7)] !== undefined) detail(byId[+h.slice(7)]);
  if (h === '#selfcheck') {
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
    out.timing_ms = { parse: +(T1 - T0).toFixed(1), build: +(T2 - T1).toFixed(1), ready: +T3.toFixed(1) };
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
