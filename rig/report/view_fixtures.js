// rig view of a room of several luminaires: the room under any setting (each luminaire
// its own levels) and its plan, formed in the page from per-luminaire basis images and
// tables (rig/analysis/view_fixtures_data.py). The data is the JSON in #view-data
// (rig/report/view_fixtures.py); no request leaves the page.
"use strict";
(function () {
  const data = JSON.parse(document.getElementById("view-data").textContent);
  const meta = data.meta;
  const A = RigView.decodeAll(data.arrays);

  const W = meta.width, H = meta.height, N3 = W * H * 3;
  const K1 = meta.k + 1, M2 = meta.materials, bounds = meta.bounds, G = M2 * K1 * 3;
  const pixel = A.pixel, F = pixel.length;
  const fixtures = meta.fixtures, NF = fixtures.length, S = meta.sensors.length;
  const WL = meta.spectrum_wavelengths.length, LW = 3 + WL;
  const names = [...new Set(fixtures.flatMap(g => g.channels))];  // the master's channels

  // per luminaire its 1 + k basis images (float16 rows over the fragments)
  const basisRows = fixtures.map((g, i) => Array.from({length: K1},
    (_, j) => A["rows" + i].subarray(j * F, (j + 1) * F)));
  const models = meta.models.map((m, j) => ({
    darkColours: A["model" + j + "_dark_colours"], darkLight: A["model" + j + "_dark_light"],
    fullY: m.full_Y,
    channels: m.kinds.map((kind, c) => ({
      kind: kind, terms: m.terms[c], knots: A["model" + j + "_c" + c + "_knots"],
      table: A["model" + j + "_c" + c + "_table"], colours: A["model" + j + "_c" + c + "_colours"],
      light: A["model" + j + "_c" + c + "_light"]}))}));
  const sensorTables = fixtures.map((g, i) => g.channels.map((c, ci) => A["sensors" + i + "_" + ci]));

  // -- a channel at a level: its basis terms [index, weight] (knots joined linearly, or
  //    the per-level coefficients of its SVD) ------------------------------------------------
  function terms(ch, L) {
    if (ch.kind === "table") {
      const out = [], r = ch.terms;
      for (let j = 0; j < r; j++) out.push([j, ch.table[L * r + j]]);
      return out;
    }
    const k = ch.knots, n = k.length;
    if (n === 1) return [[0, 1]];
    let lo = 0, hi = n;  // the first knot >= L
    while (lo < hi) { const mid = (lo + hi) >> 1; if (k[mid] < L) lo = mid + 1; else hi = mid; }
    const u = Math.min(Math.max(lo, 1), n - 1), l = u - 1, t = (L - k[l]) / (k[u] - k[l]);
    return [[l, 1 - t], [u, t]];
  }
  function addScaled(out, table, offset, w, n) {
    for (let j = 0; j < n; j++) out[j] += w * table[offset + j];
  }
  // luminaire i at its levels, net of its dark: colours per material (G), light (XYZ and
  // spectrum, LW), sensors (S * 3)
  function net(i) {
    const g = fixtures[i], model = models[g.model];
    const out = {colours: new Float64Array(G), light: new Float64Array(LW),
      sensors: new Float64Array(S * 3), lit: false};
    g.channels.forEach((c, ci) => {
      const L = state.levels[i][ci];
      if (!L) return;
      out.lit = true;
      const ch = model.channels[ci], sensors = sensorTables[i][ci];
      for (const [j, w] of terms(ch, L)) {
        if (!w) continue;
        addScaled(out.colours, ch.colours, j * G, w, G);
        addScaled(out.light, ch.light, j * LW, w, LW);
        addScaled(out.sensors, sensors, j * S * 3, w, S * 3);
      }
    });
    return out;
  }

  // -- the image: the dark (formed once) plus each lit luminaire's basis images times its
  //    colours, fragment by fragment, then summed into pixels ------------------------------------
  function addFragments(out, i, colours) {
    const R = basisRows[i], scales = fixtures[i].scales;
    for (let m = 0; m < M2; m++) {
      const a = bounds[m], b = bounds[m + 1];
      if (b <= a) continue;
      for (let j = 0; j < K1; j++) {
        const o = (m * K1 + j) * 3, s = scales[j];
        const gx = colours[o] * s, gy = colours[o + 1] * s, gz = colours[o + 2] * s;
        if (gx === 0 && gy === 0 && gz === 0) continue;
        const r = R[j];
        for (let f = a, q = 3 * a; f < b; f++, q += 3) {
          const v = r[f];
          out[q] += v * gx; out[q + 1] += v * gy; out[q + 2] += v * gz;
        }
      }
    }
  }
  function addEmission(out, i, colours) {  // the pixels that see luminaire i's own
    if (!fixtures[i].emission) return;
    const p = A["emission_pixels" + i], v = A["emission_values" + i], o = (M2 - 1) * K1 * 3;
    for (let n = 0; n < p.length; n++) {
      const q = 3 * p[n], e = v[n] * Math.PI;
      out[q] += e * colours[o]; out[q + 1] += e * colours[o + 1]; out[q + 2] += e * colours[o + 2];
    }
  }
  const darkFragments = new Float32Array(F * 3), darkPixels = new Float32Array(N3);
  fixtures.forEach((g, i) => {
    addFragments(darkFragments, i, models[g.model].darkColours);
    addEmission(darkPixels, i, models[g.model].darkColours);
  });
  if (A.constant) for (let q = 0; q < N3; q++) darkPixels[q] += A.constant[q] * meta.constant_scale;
  const fragments = new Float32Array(F * 3), xyz = new Float32Array(N3);
  const canvas = document.getElementById("room");
  const room = new RigView.Room(canvas, W, H, A.luminaire);

  function formImage(nets) {
    fragments.set(darkFragments);
    xyz.set(darkPixels);
    nets.forEach((n, i) => { if (n.lit) { addFragments(fragments, i, n.colours); addEmission(xyz, i, n.colours); } });
    for (let f = 0, q = 0; f < F; f++, q += 3) {
      const p = 3 * pixel[f];
      xyz[p] += fragments[q]; xyz[p + 1] += fragments[q + 1]; xyz[p + 2] += fragments[q + 2];
    }
  }

  // -- the setting: each luminaire's levels; the query string, a tune run's ------------------
  const state = {levels: fixtures.map(g => new Array(g.channels.length).fill(0)),
    exposure: "auto", fixed: 100, white: "D65", dimBase: null};
  function clampLevel(i, ci, v) {
    const top = fixtures[i].highest[ci];
    return Number.isFinite(v) ? Math.min(Math.max(Math.round(v), 0), top) : 0;
  }
  function loadTune() {
    if (!meta.tune) return;
    fixtures.forEach((g, i) => { state.levels[i] = meta.tune.setting[g.name].slice(); });
  }
  loadTune();
  const query = new URLSearchParams(window.location.search);
  names.forEach(c => {  // ?R=.. sets every luminaire's R, as the one-luminaire page's pattern
    const v = Number(query.get(c));
    if (query.has(c) && Number.isInteger(v))
      fixtures.forEach((g, i) => { const ci = g.channels.indexOf(c); if (ci >= 0) state.levels[i][ci] = clampLevel(i, ci, v); });
  });
  fixtures.forEach((g, i) => {  // ?L1=R,G,B,Y: one luminaire, in its channels' order
    if (!query.has(g.name)) return;
    const parts = query.get(g.name).split(",").map(Number);
    if (parts.length === g.channels.length && parts.every(Number.isInteger))
      parts.forEach((v, ci) => { state.levels[i][ci] = clampLevel(i, ci, v); });
  });
  RigView.readQueryView(query, state);

  // -- sensors, the light's spectrum and xy, the plan ----------------------------------------
  const cctDuv = RigView.makeCCT(A.planck), fmt = RigView.fmt;
  function sum(nets, part, dark, n) {
    const out = Float64Array.from(dark);
    nets.forEach(v => { if (v.lit) for (let j = 0; j < n; j++) out[j] += v[part][j]; });
    return out;
  }
  function lights(nets) {  // each luminaire's light (dark + net): XYZ then its spectrum
    return nets.map((v, i) => {
      const dark = models[fixtures[i].model].darkLight, out = Float64Array.from(dark);
      if (v.lit) for (let j = 0; j < LW; j++) out[j] += v.light[j];
      return out;
    });
  }
  function fillSensorTable(rows) {
    const tbody = document.querySelector("#sensor-table tbody");
    RigView.fillSensors(tbody, rows, false);
    if (!meta.tune) return;
    Array.from(tbody.rows).forEach((tr, s) => {
      const name = meta.sensors[s], target = meta.tune.targets[name];
      const measured = meta.tune.measured[name];
      const cells = [target ? (target.E_min ? "≥ " : "") + fmt(target.E, 1) +
        (target.x !== undefined ? " at x " + fmt(target.x, 4) + ", y " + fmt(target.y, 4) : "") : "-",
        measured !== undefined ? fmt(measured, 2) : "-"];
      cells.forEach((text, k) => {
        const td = document.createElement("td");
        td.className = k ? "measured" : "target";
        td.textContent = text;
        tr.appendChild(td);
      });
    });
  }
  function drawLight(each) {
    const total = new Float64Array(LW);
    each.forEach(l => { for (let j = 0; j < LW; j++) total[j] += l[j]; });
    for (let j = 0; j < 3; j++) total[j] += meta.fixed_white[j];
    RigView.plotSpectrum("spectrum", meta.spectrum_wavelengths, total.subarray(3), meta.spectrum_unit);
    const s = total[0] + total[1] + total[2];
    const xy = s > 0 ? [total[0] / s, total[1] / s] : [NaN, NaN];
    const [T, duv] = cctDuv(total[0], total[1], total[2]);
    document.getElementById("pattern-note").textContent = "The light of " + NF +
      " luminaires: the sum of their spectra (" + meta.spectrum_unit + "), x " + fmt(xy[0], 4) +
      ", y " + fmt(xy[1], 4) + ", CCT " + fmt(T, 0) + " K, Duv " + fmt(duv, 4) + ".";
    return xy;
  }
  function white(each) {  // what rig render --white pattern adapts from
    const w = meta.fixed_white.slice();
    each.forEach((l, i) => { for (let j = 0; j < 3; j++) w[j] += fixtures[i].factor * l[j]; });
    return w;
  }
  const svg = document.getElementById("plan");
  const reach = meta.plan.radius * Number(svg.dataset.pxPerM);
  const circles = fixtures.map(g => Array.from(svg.querySelectorAll("circle.luminaire")).filter(
    c => c.dataset.fixture === g.name));
  const labels = {};
  svg.querySelectorAll("text.lx").forEach(t => { labels[t.dataset.sensor] = t; });
  function colourOf(XYZ) {  // the light's chromaticity as an sRGB colour, brightest at 1
    const m = meta.srgb_matrix;
    const rgb = [0, 1, 2].map(i => Math.max(m[3 * i] * XYZ[0] + m[3 * i + 1] * XYZ[1] + m[3 * i + 2] * XYZ[2], 0));
    const top = Math.max(...rgb);
    if (!(top > 0)) return "#ffffff";
    return "#" + rgb.map(v => {
      const l = v / top, s = l <= 0.0031308 ? 12.92 * l : 1.055 * Math.pow(l, 1 / 2.4) - 0.055;
      return Math.round(Math.min(Math.max(s, 0), 1) * 255).toString(16).padStart(2, "0");
    }).join("");
  }
  const shares = new Array(NF).fill(0);
  function drawPlan(nets, each, sensors) {
    fixtures.forEach((g, i) => {
      const fullY = models[g.model].fullY;
      shares[i] = nets[i].lit && fullY > 0 ? Math.max(nets[i].light[1] / fullY, 0) : 0;
      const r = reach * Math.sqrt(shares[i]);
      circles[i].forEach(c => {
        c.setAttribute("r", r.toFixed(2));
        c.setAttribute("fill", colourOf(each[i]));
        c.dataset.share = shares[i].toFixed(6);
      });
      document.getElementById("share-" + i).textContent = (100 * shares[i]).toFixed(1) + " %";
    });
    document.getElementById("share-all").textContent =
      (100 * shares.reduce((a, b) => a + b, 0) / Math.max(NF, 1)).toFixed(1) + " % mean";
    meta.sensors.forEach((name, s) => {
      if (labels[name]) labels[name].textContent = name + " " + fmt(sensors[3 * s + 1], 1) + " lx";
    });
  }

  // -- redraw on every change --------------------------------------------------------------
  window.viewRedraws = 0;
  window.viewInputMs = [];
  function redraw() {
    performance.mark("redraw-start");
    const nets = fixtures.map((g, i) => net(i));
    const each = lights(nets);
    formImage(nets);
    const exposure = state.exposure === "auto" ? room.autoExposure(xyz) : state.fixed;
    let M = meta.srgb_matrix;
    if (state.white === "pattern") M = RigView.mat3(M, RigView.adaptation(meta, white(each)));
    room.paint(xyz, exposure, M);
    performance.measure("room", "redraw-start");
    const sensors = sum(nets, "sensors", A.sensor_dark, S * 3);
    const rows = RigView.sensorRows(meta.sensors, sensors, cctDuv);
    fillSensorTable(rows);
    RigView.plotXY("xy", A.locus, meta.srgb_xy, drawLight(each), rows);
    drawPlan(nets, each, sensors);
    document.getElementById("exposure-note").textContent = RigView.exposureText(state, exposure);
    document.getElementById("exposure-value").value = exposure.toPrecision(4);
    document.getElementById("query").textContent = "?" + fixtures.map((g, i) =>
      encodeURIComponent(g.name) + "=" + state.levels[i].join(",")).join("&");
    showSliders();
    performance.measure("redraw", "redraw-start");
    window.viewRedraws++;
    return rows;
  }

  // -- the sliders: a group per luminaire, the master (every luminaire's channel; dim all) ---
  function control(kind, group, channel) {
    return document.getElementById(kind + "-" + group + "-" + channel);
  }
  function showSliders() {
    fixtures.forEach((g, i) => g.channels.forEach((c, ci) => {
      control("slider", i, c).value = control("number", i, c).value = state.levels[i][ci];
    }));
    names.forEach(c => {
      const values = [];
      fixtures.forEach((g, i) => { const ci = g.channels.indexOf(c); if (ci >= 0) values.push(state.levels[i][ci]); });
      const same = values.every(v => v === values[0]);
      const shown = same ? values[0] : Math.round(values.reduce((a, b) => a + b, 0) / values.length);
      ["slider", "number"].forEach(kind => {
        const el = control(kind, "all", c);
        el.value = shown;
        el.classList.toggle("mixed", !same);
        el.title = same ? "every luminaire's " + c : "the luminaires differ (mean shown); moving it sets every luminaire's " + c;
      });
    });
    if (state.dimBase === null) control("slider", "all", "dim").value = control("number", "all", "dim").value = 100;
  }
  function setAll(c, v) {
    fixtures.forEach((g, i) => { const ci = g.channels.indexOf(c); if (ci >= 0) state.levels[i][ci] = clampLevel(i, ci, v); });
  }
  function dim(percent) {
    if (state.dimBase === null) state.dimBase = state.levels.map(l => l.slice());
    const p = Math.min(Math.max(percent, 0), 100) / 100;
    state.levels = state.dimBase.map((l, i) => l.map((v, ci) => clampLevel(i, ci, v * p)));
  }
  function changed(group, channel, value) {
    if (group === "all" && channel === "dim") dim(value);
    else {
      state.dimBase = null;
      if (group === "all") setAll(channel, value);
      else state.levels[group][fixtures[group].channels.indexOf(channel)] = clampLevel(group, fixtures[group].channels.indexOf(channel), value);
    }
    redraw();
  }
  document.querySelectorAll("#controls input[type=range][data-group]").forEach(slider => {
    const group = slider.dataset.group === "all" ? "all" : Number(slider.dataset.group);
    const channel = slider.dataset.channel;
    slider.addEventListener("input", event => {
      changed(group, channel, Number(slider.value));
      window.viewInputMs.push(performance.now() - event.timeStamp);  // for rig bench view
    });
    control("number", group, channel).addEventListener("change", event => {
      changed(group, channel, Number(event.target.value));
    });
  });
  RigView.wireViewControls(state, redraw);
  if (meta.tune) document.getElementById("tune-load").addEventListener("click", () => {
    state.dimBase = null;
    loadTune();
    redraw();
  });
  circles.forEach((list, i) => list.forEach(c => c.addEventListener("click", () => {
    document.querySelectorAll("fieldset.group.picked").forEach(f => f.classList.remove("picked"));
    const group = document.getElementById("group-" + i);
    group.classList.add("picked");
    group.scrollIntoView({block: "nearest"});
    control("slider", i, fixtures[i].channels[0]).focus();
  })));

  const rows = redraw();
  if (query.get("snapshot") === "1") {
    document.getElementById("snapshot").src = canvas.toDataURL("image/png");
    RigView.fillSensors(document.querySelector("#sensors tbody"), rows, true);
    document.body.dataset.snapshot = "ready";
  }
  // for the tests: the page's CCT, its image (XYZ, cd/m²), levels and luminous shares
  window.viewCCT = cctDuv;
  window.viewXYZ = () => Array.from(xyz);
  window.viewLevels = () => Object.fromEntries(fixtures.map((g, i) => [g.name, state.levels[i].slice()]));
  window.viewShares = () => Object.fromEntries(fixtures.map((g, i) => [g.name, shares[i]]));
  document.body.dataset.viewReady = "true";
})();
