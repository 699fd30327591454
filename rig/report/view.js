// rig view: the room under any pattern, formed in the page from its basis images.
// The data is the JSON in #view-data (rig/report/view.py); no request leaves the page.
"use strict";
(function () {
  const data = JSON.parse(document.getElementById("view-data").textContent);
  const meta = data.meta;
  const C = meta.channels.length;

  const A = RigView.decodeAll(data.arrays);

  const W = meta.width, H = meta.height, N = W * H, N3 = N * 3;
  const ranks = meta.ranks, K = 1 + ranks.reduce((a, b) => a + b, 0);
  const basis = [];
  for (let k = 0; k < K; k++) basis.push(A.images.subarray(k * N3, (k + 1) * N3));
  const levelsTop = meta.highest_level;
  const xyz = new Float32Array(N3);
  const canvas = document.getElementById("room");
  const room = new RigView.Room(canvas, W, H, A.luminaire);  // luminaire: 1 where a pixel sees one

  // -- the pattern -----------------------------------------------------------------------
  const state = {levels: new Array(C).fill(0), exposure: "auto", fixed: 100, white: "D65"};
  if (meta.initial) state.levels = meta.initial.slice();  // a tune run's last pattern
  const query = new URLSearchParams(window.location.search);
  meta.channels.forEach((c, i) => {
    const v = Number(query.get(c));
    if (query.has(c) && Number.isInteger(v)) state.levels[i] = Math.min(Math.max(v, 0), levelsTop[i]);
  });
  RigView.readQueryView(query, state);

  function sumTable(dark, table, stride) {  // dark (stride,) + sum_c table[c, L_c] (stride,)
    const out = Float64Array.from(dark);
    for (let c = 0; c < C; c++) {
      const base = (c * (meta.max_level + 1) + state.levels[c]) * stride;
      for (let j = 0; j < stride; j++) out[j] += table[base + j];
    }
    return out;
  }

  function weights() {
    const w = [meta.scale0];
    for (let c = 0; c < C; c++) {
      const table = A["coef" + c], r = ranks[c], L = state.levels[c];
      for (let j = 0; j < r; j++) w.push(table[L * r + j]);
    }
    return w;
  }

  function accumulate(w) {  // xyz = sum_k w_k basis_k, four images a pass
    const live = [];
    for (let k = 0; k < K; k++) if (w[k] !== 0) live.push(k);
    xyz.fill(0);
    for (let g = 0; g < live.length; g += 4) {
      const k = live.slice(g, g + 4);
      while (k.length < 4) k.push(-1);
      const b0 = basis[k[0]], w0 = w[k[0]];
      const b1 = k[1] >= 0 ? basis[k[1]] : b0, w1 = k[1] >= 0 ? w[k[1]] : 0;
      const b2 = k[2] >= 0 ? basis[k[2]] : b0, w2 = k[2] >= 0 ? w[k[2]] : 0;
      const b3 = k[3] >= 0 ? basis[k[3]] : b0, w3 = k[3] >= 0 ? w[k[3]] : 0;
      for (let i = 0; i < N3; i++) xyz[i] += w0 * b0[i] + w1 * b1[i] + w2 * b2[i] + w3 * b3[i];
    }
  }

  function drawRoom() {
    accumulate(weights());
    const exposure = state.exposure === "auto" ? room.autoExposure(xyz) : state.fixed;
    let M = meta.srgb_matrix;
    if (state.white === "pattern") M = RigView.mat3(M, RigView.adaptation(meta, Array.from(
      sumTable(A.white_dark, A.white_table, 3))));
    room.paint(xyz, exposure, M);
    return exposure;
  }

  const cctDuv = RigView.makeCCT(A.planck), fmt = RigView.fmt;

  function sensorRows() {
    const S = meta.sensors.length;
    return RigView.sensorRows(meta.sensors, sumTable(A.sensor_dark, A.sensor_table, 3 * S),
      cctDuv);
  }

  // -- the pattern's spectrum and xy ------------------------------------------------------
  function drawSpectrum() {
    const S = sumTable(A.spectrum_dark, A.spectrum_table, meta.spectrum_wavelengths.length);
    RigView.plotSpectrum("spectrum", meta.spectrum_wavelengths, S, meta.spectrum_unit);
    const XYZ = sumTable(A.pattern_dark, A.pattern_table, 3), sum = XYZ[0] + XYZ[1] + XYZ[2];
    const xy = sum > 0 ? [XYZ[0] / sum, XYZ[1] / sum] : [NaN, NaN];
    const [T, duv] = cctDuv(XYZ[0], XYZ[1], XYZ[2]);
    document.getElementById("pattern-note").textContent = "Pattern " + patternText() +
      ": sum of its channels' spectra (" + meta.spectrum_note + "); " + fmt(XYZ[1], 2) +
      " lx at the spectroradiometer, x " + fmt(xy[0], 4) + ", y " + fmt(xy[1], 4) + ", CCT " +
      fmt(T, 0) + " K, Duv " + fmt(duv, 4) + ".";
    return xy;
  }

  function drawXY(xy, sensors) {
    RigView.plotXY("xy", A.locus, meta.srgb_xy, xy, sensors);
  }

  // -- the grid run's nearest measured pattern, the photograph ----------------------------
  function patternText() {
    return meta.channels.map((c, i) => c + "=" + state.levels[i]).join(",");
  }
  function drawGrid() {
    const area = document.getElementById("grid-area");
    if (!data.grid) return;
    const G = data.grid, levels = A.grid_levels, n = levels.length / C;
    let best = 0, bestD = Infinity;
    for (let i = 0; i < n; i++) {
      let d = 0;
      for (let c = 0; c < C; c++) { const e = levels[i * C + c] - state.levels[c]; d += e * e; }
      if (d < bestD) { bestD = d; best = i; }
    }
    const lv = meta.channels.map((c, k) => c + "=" + levels[best * C + k]).join(",");
    const dE = A.grid_delta_e[best], cls = A.grid_class[best];
    area.innerHTML = "";
    const h = document.createElement("h3");
    h.textContent = "Nearest measured pattern of run " + G.run;
    const p = document.createElement("p");
    p.id = "grid-nearest";
    p.textContent = lv + (bestD ? " (distance " + Math.sqrt(bestD).toFixed(0) + " levels)" :
      " (this pattern)") + ": meter " + fmt(A.grid_Y[best], 2) + " lx, x " +
      fmt(A.grid_x[best], 4) + ", y " + fmt(A.grid_y[best], 4) + "; simulated against " +
      "measured ΔE*ab " + fmt(dE, 2) + ", class " + (cls >= 0 ? G.classes[cls] : "-") +
      (G.virtual ? " (VIRTUAL meter)" : "") + ".";
    area.appendChild(h); area.appendChild(p);
  }
  function drawPhoto() {
    const img = document.getElementById("photo"), note = document.getElementById("photo-note");
    if (!meta.photos) { note.textContent = ""; return; }
    const found = data.photos[patternText()];
    if (found) {
      if (img.dataset.file !== found.file) { img.src = found.src; img.dataset.file = found.file; }
      img.hidden = false;
      note.textContent = (found.virtual ? "VIRTUAL photograph " : "Photograph ") + found.file;
    } else {
      img.hidden = true;
      note.textContent = "No photograph of " + patternText() + "; photographed: " +
        Object.keys(data.photos).join("; ");
    }
  }

  // -- redraw on every change ----------------------------------------------------------------
  window.viewRedraws = 0;
  window.viewInputMs = [];
  function redraw() {
    performance.mark("redraw-start");
    const exposure = drawRoom();
    performance.measure("room", "redraw-start");
    const rows = sensorRows();
    RigView.fillSensors(document.querySelector("#sensor-table tbody"), rows, false);
    drawXY(drawSpectrum(), rows);
    drawGrid();
    drawPhoto();
    document.getElementById("exposure-note").textContent = RigView.exposureText(state, exposure);
    document.getElementById("exposure-value").value = exposure.toPrecision(4);
    const q = "?" + meta.channels.map((c, i) => c + "=" + state.levels[i]).join("&");
    document.getElementById("query").textContent = q;
    performance.measure("redraw", "redraw-start");
    window.viewRedraws++;
    return rows;
  }

  meta.channels.forEach((c, i) => {
    const slider = document.getElementById("slider-" + c);
    const number = document.getElementById("number-" + c);
    slider.value = number.value = state.levels[i];
    slider.addEventListener("input", event => {
      state.levels[i] = Number(slider.value);
      number.value = slider.value;
      redraw();
      window.viewInputMs.push(performance.now() - event.timeStamp);  // for rig bench view
    });
    number.addEventListener("change", () => {
      const v = Math.round(Number(number.value));
      state.levels[i] = Number.isFinite(v) ? Math.min(Math.max(v, 0), levelsTop[i]) : 0;
      number.value = slider.value = state.levels[i];
      redraw();
    });
  });
  RigView.wireViewControls(state, redraw);

  const rows = redraw();
  if (query.get("snapshot") === "1") {
    document.getElementById("snapshot").src = canvas.toDataURL("image/png");
    RigView.fillSensors(document.querySelector("#sensors tbody"), rows, true);
    document.body.dataset.snapshot = "ready";
  }
  window.viewCCT = cctDuv;  // for the tests: the page's CCT, Duv of any XYZ
  document.body.dataset.viewReady = "true";
})();
