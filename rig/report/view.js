// rig view: the room under any pattern, formed in the page from its basis images.
// The data is the JSON in #view-data (rig/report/view.py); no request leaves the page.
"use strict";
(function () {
  const data = JSON.parse(document.getElementById("view-data").textContent);
  const meta = data.meta;
  const C = meta.channels.length;

  // -- arrays: little-endian base64, float16 through a table of all 65536 values ---------
  let halves = null;
  function halfTable() {
    const t = new Float32Array(65536);
    for (let h = 0; h < 65536; h++) {
      const s = h & 0x8000 ? -1 : 1, e = (h >> 10) & 0x1f, m = h & 0x3ff;
      t[h] = s * (e === 0 ? m * Math.pow(2, -24) :
        e === 31 ? (m ? NaN : Infinity) : (1 + m / 1024) * Math.pow(2, e - 15));
    }
    return t;
  }
  function decode(field) {
    const text = atob(field.b64);
    const bytes = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
    switch (field.dtype) {
      case "float64": return new Float64Array(bytes.buffer);
      case "float32": return new Float32Array(bytes.buffer);
      case "int16": return new Int16Array(bytes.buffer);
      case "uint8": return bytes;
      case "float16": {
        halves = halves || halfTable();
        const h = new Uint16Array(bytes.buffer), out = new Float32Array(h.length);
        for (let i = 0; i < h.length; i++) out[i] = halves[h[i]];
        return out;
      }
    }
    throw new Error("unknown dtype " + field.dtype);
  }
  const A = {};
  for (const name in data.arrays) A[name] = decode(data.arrays[name]);

  const W = meta.width, H = meta.height, N = W * H, N3 = N * 3;
  const ranks = meta.ranks, K = 1 + ranks.reduce((a, b) => a + b, 0);
  const basis = [];
  for (let k = 0; k < K; k++) basis.push(A.images.subarray(k * N3, (k + 1) * N3));
  const levelsTop = meta.highest_level;
  const lamp = A.luminaire;  // 1 where a pixel sees a luminaire
  const open = [];
  for (let p = 0; p < N; p++) if (!lamp[p]) open.push(p);
  const sortedY = new Float32Array(open.length || 1);
  const xyz = new Float32Array(N3);
  const canvas = document.getElementById("room");
  const context = canvas.getContext("2d");
  const pixels = context.createImageData(W, H);
  for (let p = 0; p < N; p++) pixels.data[4 * p + 3] = 255;
  const encode = new Uint8Array(65536);  // linear sRGB quantised to 1/65535 -> 8 bit
  for (let i = 0; i < 65536; i++) {
    const v = i / 65535;
    const s = v <= 0.0031308 ? 12.92 * v : 1.055 * Math.pow(v, 1 / 2.4) - 0.055;
    encode[i] = Math.round(Math.min(Math.max(s, 0), 1) * 255);
  }

  // -- the pattern -----------------------------------------------------------------------
  const state = {levels: new Array(C).fill(0), exposure: "auto", fixed: 100, white: "D65"};
  const query = new URLSearchParams(window.location.search);
  meta.channels.forEach((c, i) => {
    const v = Number(query.get(c));
    if (query.has(c) && Number.isInteger(v)) state.levels[i] = Math.min(Math.max(v, 0), levelsTop[i]);
  });
  if (query.get("white") === "pattern") state.white = "pattern";
  if (query.has("exposure") && Number(query.get("exposure")) > 0) {
    state.exposure = "fixed";
    state.fixed = Number(query.get("exposure"));
  }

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

  function mat3(a, b) {
    const o = new Array(9).fill(0);
    for (let i = 0; i < 3; i++) for (let j = 0; j < 3; j++) for (let k = 0; k < 3; k++)
      o[3 * i + j] += a[3 * i + k] * b[3 * k + j];
    return o;
  }
  function apply(m, v) {
    return [0, 1, 2].map(i => m[3 * i] * v[0] + m[3 * i + 1] * v[1] + m[3 * i + 2] * v[2]);
  }

  // Bradford von Kries from the pattern's white to D65, as rig render's --white pattern
  function adaptation(whiteXYZ) {
    const B = meta.bradford, Bi = meta.bradford_inverse;
    const w = whiteXYZ.map(v => v / whiteXYZ[1]);
    const src = apply(B, w), dst = apply(B, meta.d65_XYZ);
    const D = [dst[0] / src[0], 0, 0, 0, dst[1] / src[1], 0, 0, 0, dst[2] / src[2]];
    return mat3(Bi, mat3(D, B));
  }

  // the k-th smallest of a (0-based; a is reordered): Hoare's selection, O(n); after it
  // every element right of k is >= a[k]
  function select(a, k) {
    let lo = 0, hi = a.length - 1;
    while (hi > lo) {
      const pivot = a[(lo + hi) >> 1];
      let i = lo, j = hi;
      while (i <= j) {
        while (a[i] < pivot) i++;
        while (a[j] > pivot) j--;
        if (i <= j) { const t = a[i]; a[i] = a[j]; a[j] = t; i++; j--; }
      }
      if (k <= j) hi = j; else if (k >= i) lo = i; else break;
    }
    return a[k];
  }

  function autoExposure() {  // numpy's percentile 99 (linear), as rig render picks it
    const n = open.length;
    if (!n) return 1;
    for (let j = 0; j < n; j++) sortedY[j] = xyz[3 * open[j] + 1];
    const at = 0.99 * (n - 1), lo = Math.floor(at);
    const low = select(sortedY, lo);
    let high = low;
    if (lo + 1 < n) {
      high = Infinity;
      for (let j = lo + 1; j < n; j++) if (sortedY[j] < high) high = sortedY[j];
    }
    const e = low + (high - low) * (at - lo);
    return e > 0 ? e : 1;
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
    const exposure = state.exposure === "auto" ? autoExposure() : state.fixed;
    let M = meta.srgb_matrix;
    if (state.white === "pattern") M = mat3(M, adaptation(Array.from(
      sumTable(A.white_dark, A.white_table, 3))));
    const s = 65535 / exposure, out = pixels.data;
    const [m0, m1, m2, m3, m4, m5, m6, m7, m8] = M.map(v => v * s);
    for (let p = 0, q = 0; p < N3; p += 3, q += 4) {
      const X = xyz[p], Y = xyz[p + 1], Z = xyz[p + 2];
      let r = m0 * X + m1 * Y + m2 * Z, g = m3 * X + m4 * Y + m5 * Z,
        b = m6 * X + m7 * Y + m8 * Z;
      r = r < 0 ? 0 : r > 65535 ? 65535 : r;
      g = g < 0 ? 0 : g > 65535 ? 65535 : g;
      b = b < 0 ? 0 : b > 65535 ? 65535 : b;
      out[q] = encode[(r + 0.5) | 0];
      out[q + 1] = encode[(g + 0.5) | 0];
      out[q + 2] = encode[(b + 0.5) | 0];
    }
    context.putImageData(pixels, 0, 0);
    return exposure;
  }

  // -- CCT and Duv: Ohno (2013) on colour-science's Planckian table, as it computes them --
  const planck = A.planck, P = planck.length / 3;
  function cctDuv(X, Y, Z) {
    const d = X + 15 * Y + 3 * Z;
    if (!(d > 0)) return [NaN, NaN];
    const u = 4 * X / d, v = 6 * Y / d;
    let best = 0, bestD = Infinity;
    for (let i = 0; i < P; i++) {
      const du = planck[3 * i + 1] - u, dv = planck[3 * i + 2] - v, d2 = du * du + dv * dv;
      if (d2 < bestD) { bestD = d2; best = i; }
    }
    const i = Math.min(Math.max(best, 1), P - 2);
    const dist = j => Math.hypot(planck[3 * j + 1] - u, planck[3 * j + 2] - v);
    const Tp = planck[3 * (i - 1)], up = planck[3 * (i - 1) + 1], vp = planck[3 * (i - 1) + 2];
    const Ti = planck[3 * i], Tn = planck[3 * (i + 1)], un = planck[3 * (i + 1) + 1],
      vn = planck[3 * (i + 1) + 2];
    const dp = dist(i - 1), di = dist(i), dn = dist(i + 1);
    const l = Math.hypot(un - up, vn - vp), x = (dp * dp - dn * dn + l * l) / (2 * l);
    const Tt = Tp + (Tn - Tp) * (x / l), vtx = vp + (vn - vp) * (x / l);
    const sign = Math.sign(v - vtx), Dt = Math.sqrt(dp * dp - x * x) * sign;
    if (Math.abs(Dt) < 0.002) return [Tt, Dt];
    const Xp = (Tn - Ti) * (Tp - Tn) * (Ti - Tp);
    const a = (Tp * (dn - di) + Ti * (dp - dn) + Tn * (di - dp)) / Xp;
    const b = -(Tp * Tp * (dn - di) + Ti * Ti * (dp - dn) + Tn * Tn * (di - dp)) / Xp;
    const c = -(dp * (Tn - Ti) * Ti * Tn + di * (Tp - Tn) * Tp * Tn + dn * (Ti - Tp) * Tp * Ti) / Xp;
    const T = -b / (2 * a);
    return [T, (a * T * T + b * T + c) * sign];
  }

  function sensorRows() {
    const S = meta.sensors.length;
    const all = sumTable(A.sensor_dark, A.sensor_table, 3 * S);
    return meta.sensors.map((name, s) => {
      const X = all[3 * s], Y = all[3 * s + 1], Z = all[3 * s + 2], sum = X + Y + Z;
      const [T, duv] = cctDuv(X, Y, Z);
      return {name: name, lx: Y, x: sum > 0 ? X / sum : NaN, y: sum > 0 ? Y / sum : NaN,
        cct: T, duv: duv};
    });
  }

  function fmt(v, digits) { return Number.isFinite(v) ? v.toFixed(digits) : "-"; }
  function fillSensors(tbody, rows, exact) {
    tbody.textContent = "";
    for (const r of rows) {
      const tr = document.createElement("tr");
      const cells = exact ? [r.name, String(r.lx), String(r.x), String(r.y), String(r.cct),
        String(r.duv)] : [r.name, fmt(r.lx, 2), fmt(r.x, 4), fmt(r.y, 4), fmt(r.cct, 0),
        fmt(r.duv, 4)];
      cells.forEach((text, i) => {
        const td = document.createElement("td");
        td.textContent = text;
        if (i === 0) td.className = "text";
        tr.appendChild(td);
      });
      tbody.appendChild(tr);
    }
  }

  // -- the pattern's spectrum and xy ------------------------------------------------------
  function drawSpectrum() {
    const S = sumTable(A.spectrum_dark, A.spectrum_table, meta.spectrum_wavelengths.length);
    const g = document.getElementById("spectrum").getContext("2d"), w = 520, h = 260;
    const wl = meta.spectrum_wavelengths, left = 50, bottom = h - 30;
    g.clearRect(0, 0, w, h);
    const top = Math.max(...S, 1e-30);
    g.strokeStyle = "#888"; g.strokeRect(left, 20, w - left - 10, bottom - 20);
    g.fillStyle = "#222"; g.font = "11px sans-serif";
    for (let nm = 400; nm <= 780; nm += 50) {
      const x = left + (nm - wl[0]) / (wl[wl.length - 1] - wl[0]) * (w - left - 10);
      g.fillText(String(nm), x - 10, bottom + 14);
    }
    g.fillText("nm", w - 30, h - 4);
    g.fillText(meta.spectrum_unit + ", peak " + top.toPrecision(3), left, 12);
    g.beginPath(); g.strokeStyle = "#c0392b"; g.lineWidth = 1.5;
    wl.forEach((nm, j) => {
      const x = left + (nm - wl[0]) / (wl[wl.length - 1] - wl[0]) * (w - left - 10);
      const y = bottom - Math.max(S[j], 0) / top * (bottom - 25);
      j ? g.lineTo(x, y) : g.moveTo(x, y);
    });
    g.stroke();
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
    const g = document.getElementById("xy").getContext("2d"), w = 300, h = 320;
    const X = v => 30 + v / 0.8 * (w - 40), Y = v => h - 30 - v / 0.9 * (h - 40);
    g.clearRect(0, 0, w, h);
    g.strokeStyle = "#888"; g.strokeRect(X(0), Y(0.9), X(0.8) - X(0), Y(0) - Y(0.9));
    g.fillStyle = "#222"; g.font = "11px sans-serif";
    g.fillText("x", w - 12, h - 14); g.fillText("y", 6, 16);
    const locus = A.locus;
    g.beginPath(); g.strokeStyle = "#333";
    for (let i = 0; i < locus.length / 2; i++)
      i ? g.lineTo(X(locus[2 * i]), Y(locus[2 * i + 1])) : g.moveTo(X(locus[0]), Y(locus[1]));
    g.closePath(); g.stroke();
    g.beginPath(); g.strokeStyle = "#aaa";
    meta.srgb_xy.forEach((p, i) => i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])));
    g.closePath(); g.stroke();
    g.fillStyle = "#2c7fb8";
    for (const s of sensors) if (Number.isFinite(s.x)) g.fillRect(X(s.x) - 2, Y(s.y) - 2, 4, 4);
    if (Number.isFinite(xy[0])) {
      g.beginPath(); g.strokeStyle = "#c0392b"; g.lineWidth = 2;
      g.arc(X(xy[0]), Y(xy[1]), 5, 0, 2 * Math.PI); g.stroke(); g.lineWidth = 1;
    }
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
    fillSensors(document.querySelector("#sensor-table tbody"), rows, false);
    drawXY(drawSpectrum(), rows);
    drawGrid();
    drawPhoto();
    document.getElementById("exposure-note").textContent = "Exposure " +
      exposure.toPrecision(4) + " cd/m² shown as sRGB 1.0 (" + (state.exposure === "auto" ?
      "auto: the 99th percentile of the pixels that see no luminaire, as rig render" :
      "fixed") + "); white " + state.white + ".";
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
  const fixedField = document.getElementById("exposure-value");
  document.getElementById("exposure-auto").checked = state.exposure === "auto";
  document.getElementById("exposure-fixed").checked = state.exposure === "fixed";
  document.querySelectorAll("input[name=exposure]").forEach(radio =>
    radio.addEventListener("change", () => {
      state.exposure = radio.value;
      if (radio.value === "fixed" && Number(fixedField.value) > 0) state.fixed = Number(fixedField.value);
      redraw();
    }));
  fixedField.addEventListener("change", () => {
    const v = Number(fixedField.value);
    if (v > 0) { state.fixed = v; state.exposure = "fixed"; }
    document.getElementById("exposure-fixed").checked = state.exposure === "fixed";
    redraw();
  });
  const white = document.getElementById("white");
  white.value = state.white;
  white.addEventListener("change", () => { state.white = white.value; redraw(); });

  const rows = redraw();
  if (query.get("snapshot") === "1") {
    document.getElementById("snapshot").src = canvas.toDataURL("image/png");
    fillSensors(document.querySelector("#sensors tbody"), rows, true);
    document.body.dataset.snapshot = "ready";
  }
  window.viewCCT = cctDuv;  // for the tests: the page's CCT, Duv of any XYZ
  document.body.dataset.viewReady = "true";
})();
