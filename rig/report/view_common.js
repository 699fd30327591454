// rig view: what both pages share (view.js: one luminaire; view_fixtures.js: a room of
// several): the arrays' decoding, the image's exposure, white and sRGB, Ohno's CCT and
// Duv, the sensor table, the spectrum and xy plots. No request leaves the page.
"use strict";
const RigView = (function () {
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
      case "int32": return new Int32Array(bytes.buffer);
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
  function decodeAll(arrays) {
    const A = {};
    for (const name in arrays) A[name] = decode(arrays[name]);
    return A;
  }

  // -- 3 x 3 matrices (row-major), Bradford von Kries to D65 as rig render's --white ------
  function mat3(a, b) {
    const o = new Array(9).fill(0);
    for (let i = 0; i < 3; i++) for (let j = 0; j < 3; j++) for (let k = 0; k < 3; k++)
      o[3 * i + j] += a[3 * i + k] * b[3 * k + j];
    return o;
  }
  function apply(m, v) {
    return [0, 1, 2].map(i => m[3 * i] * v[0] + m[3 * i + 1] * v[1] + m[3 * i + 2] * v[2]);
  }
  function adaptation(meta, whiteXYZ) {
    const B = meta.bradford, Bi = meta.bradford_inverse;
    const w = whiteXYZ.map(v => v / whiteXYZ[1]);
    const src = apply(B, w), dst = apply(B, meta.d65_XYZ);
    const D = [dst[0] / src[0], 0, 0, 0, dst[1] / src[1], 0, 0, 0, dst[2] / src[2]];
    return mat3(Bi, mat3(D, B));
  }

  // -- the image: exposure, sRGB, the canvas ----------------------------------------------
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

  // The image's pixels that see no luminaire, a scratch array, the sRGB encoding table
  // and the canvas: paint(xyz, exposure, white) puts an XYZ image on it.
  function Room(canvas, width, height, lamp) {
    const N = width * height, open = [];
    for (let p = 0; p < N; p++) if (!lamp[p]) open.push(p);
    this.open = open;
    this.sortedY = new Float32Array(open.length || 1);
    this.context = canvas.getContext("2d");
    this.pixels = this.context.createImageData(width, height);
    for (let p = 0; p < N; p++) this.pixels.data[4 * p + 3] = 255;
    this.encode = new Uint8Array(65536);  // linear sRGB quantised to 1/65535 -> 8 bit
    for (let i = 0; i < 65536; i++) {
      const v = i / 65535;
      const s = v <= 0.0031308 ? 12.92 * v : 1.055 * Math.pow(v, 1 / 2.4) - 0.055;
      this.encode[i] = Math.round(Math.min(Math.max(s, 0), 1) * 255);
    }
  }
  Room.prototype.autoExposure = function (xyz) {  // numpy's percentile 99 (linear), as rig render
    const open = this.open, sortedY = this.sortedY, n = open.length;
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
  };
  // xyz (N * 3) shown at exposure (cd/m² as sRGB 1.0) through M (XYZ to linear sRGB)
  Room.prototype.paint = function (xyz, exposure, M) {
    const s = 65535 / exposure, out = this.pixels.data, encode = this.encode, N3 = xyz.length;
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
    this.context.putImageData(this.pixels, 0, 0);
  };
  function exposureText(state, exposure) {
    return "Exposure " + exposure.toPrecision(4) + " cd/m² shown as sRGB 1.0 (" +
      (state.exposure === "auto" ?
        "auto: the 99th percentile of the pixels that see no luminaire, as rig render" :
        "fixed") + "); white " + state.white + ".";
  }

  // -- CCT and Duv: Ohno (2013) on colour-science's Planckian table, as it computes them --
  function makeCCT(planck) {
    const P = planck.length / 3;
    return function cctDuv(X, Y, Z) {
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
    };
  }

  // -- the sensor table -----------------------------------------------------------------
  // rows of sensors' XYZ (all: S * 3, lx): name, lx, x, y, CCT, Duv
  function sensorRows(names, all, cctDuv) {
    return names.map((name, s) => {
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

  // -- the spectrum and xy ------------------------------------------------------------------
  function plotSpectrum(canvasId, wl, S, unit) {
    const g = document.getElementById(canvasId).getContext("2d"), w = 520, h = 260;
    const left = 50, bottom = h - 30;
    g.clearRect(0, 0, w, h);
    const top = Math.max(...S, 1e-30);
    g.strokeStyle = "#888"; g.strokeRect(left, 20, w - left - 10, bottom - 20);
    g.fillStyle = "#222"; g.font = "11px sans-serif";
    for (let nm = 400; nm <= 780; nm += 50) {
      const x = left + (nm - wl[0]) / (wl[wl.length - 1] - wl[0]) * (w - left - 10);
      g.fillText(String(nm), x - 10, bottom + 14);
    }
    g.fillText("nm", w - 30, h - 4);
    g.fillText(unit + ", peak " + top.toPrecision(3), left, 12);
    g.beginPath(); g.strokeStyle = "#c0392b"; g.lineWidth = 1.5;
    wl.forEach((nm, j) => {
      const x = left + (nm - wl[0]) / (wl[wl.length - 1] - wl[0]) * (w - left - 10);
      const y = bottom - Math.max(S[j], 0) / top * (bottom - 25);
      j ? g.lineTo(x, y) : g.moveTo(x, y);
    });
    g.stroke();
  }

  function plotXY(canvasId, locus, srgbXY, xy, sensors) {
    const g = document.getElementById(canvasId).getContext("2d"), w = 300, h = 320;
    const X = v => 30 + v / 0.8 * (w - 40), Y = v => h - 30 - v / 0.9 * (h - 40);
    g.clearRect(0, 0, w, h);
    g.strokeStyle = "#888"; g.strokeRect(X(0), Y(0.9), X(0.8) - X(0), Y(0) - Y(0.9));
    g.fillStyle = "#222"; g.font = "11px sans-serif";
    g.fillText("x", w - 12, h - 14); g.fillText("y", 6, 16);
    g.beginPath(); g.strokeStyle = "#333";
    for (let i = 0; i < locus.length / 2; i++)
      i ? g.lineTo(X(locus[2 * i]), Y(locus[2 * i + 1])) : g.moveTo(X(locus[0]), Y(locus[1]));
    g.closePath(); g.stroke();
    g.beginPath(); g.strokeStyle = "#aaa";
    srgbXY.forEach((p, i) => i ? g.lineTo(X(p[0]), Y(p[1])) : g.moveTo(X(p[0]), Y(p[1])));
    g.closePath(); g.stroke();
    g.fillStyle = "#2c7fb8";
    for (const s of sensors) if (Number.isFinite(s.x)) g.fillRect(X(s.x) - 2, Y(s.y) - 2, 4, 4);
    if (Number.isFinite(xy[0])) {
      g.beginPath(); g.strokeStyle = "#c0392b"; g.lineWidth = 2;
      g.arc(X(xy[0]), Y(xy[1]), 5, 0, 2 * Math.PI); g.stroke(); g.lineWidth = 1;
    }
  }

  // -- exposure and white controls: state.exposure, state.fixed, state.white ----------------
  function readQueryView(query, state) {
    if (query.get("white") === "pattern") state.white = "pattern";
    if (query.has("exposure") && Number(query.get("exposure")) > 0) {
      state.exposure = "fixed";
      state.fixed = Number(query.get("exposure"));
    }
  }
  function wireViewControls(state, redraw) {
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
  }

  return {decodeAll, mat3, adaptation, Room, exposureText, makeCCT, sensorRows, fmt,
    fillSensors, plotSpectrum, plotXY, readQueryView, wireViewControls};
})();
