// Skeleton viewer of the mocap-clean HTML report: forward kinematics of the embedded joint
// rotations, before and after side by side on one canvas, with play, scrub and span jumps.
// Plain JavaScript, no libraries: the report opens offline.
(function () {
  "use strict";

  // Cell codes (one digit per frame x joint) and their colours; the PNG plots use the same.
  var COLOURS = { 1: "#2ca02c", 2: "#ff7f0e", 3: "#9467bd", 4: "#d62728" };
  var NAMES = { 1: "corrected", 2: "novel", 3: "novel, corrected", 4: "unresolved" };
  var SPAN_COLOURS = { corrected: "#2ca02c", novel: "#ff7f0e", unresolved: "#d62728" };
  var BONE = "#555", PANEL_H = 360, TIMELINE_H = 34;

  function bytes(b64) {
    var bin = atob(b64), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out.buffer;
  }
  function f32(b64) { return b64 == null ? null : new Float32Array(bytes(b64)); }
  function i32(b64) { return b64 == null ? null : new Int32Array(bytes(b64)); }

  // Quaternions scalar first (w, x, y, z), as the report stores them.
  function qmul(a, i, b, j, out, k) {
    var aw = a[i], ax = a[i + 1], ay = a[i + 2], az = a[i + 3];
    var bw = b[j], bx = b[j + 1], by = b[j + 2], bz = b[j + 3];
    out[k] = aw * bw - ax * bx - ay * by - az * bz;
    out[k + 1] = aw * bx + ax * bw + ay * bz - az * by;
    out[k + 2] = aw * by - ax * bz + ay * bw + az * bx;
    out[k + 3] = aw * bz + ax * by - ay * bx + az * bw;
  }
  function qrot(q, i, v, j, out, k) {
    // v' = v + 2w (u x v) + 2 u x (u x v)
    var w = q[i], ux = q[i + 1], uy = q[i + 2], uz = q[i + 3];
    var vx = v[j], vy = v[j + 1], vz = v[j + 2];
    var tx = 2 * (uy * vz - uz * vy), ty = 2 * (uz * vx - ux * vz), tz = 2 * (ux * vy - uy * vx);
    out[k] = vx + w * tx + (uy * tz - uz * ty);
    out[k + 1] = vy + w * ty + (uz * tx - ux * tz);
    out[k + 2] = vz + w * tz + (ux * ty - uy * tx);
  }

  // Positions (J + ends) x 3 of one frame: p_j = p_parent + R_parent offset_j, R_j = R_parent q_j.
  function fk(d, quats, f, root) {
    var J = d.joints.length, glob = new Float64Array(J * 4);
    var pos = new Float64Array((J + d.ends.length) * 3);
    for (var j = 0; j < J; j++) {
      var p = d.parents[j], qi = (f * J + j) * 4;
      if (p < 0) {
        for (var c = 0; c < 4; c++) glob[j * 4 + c] = quats[qi + c];
        for (c = 0; c < 3; c++) pos[j * 3 + c] = root ? root[f * 3 + c] : d.offsets[j * 3 + c];
      } else {
        qmul(glob, p * 4, quats, qi, glob, j * 4);
        qrot(glob, p * 4, d.offsets, j * 3, pos, j * 3);
        for (c = 0; c < 3; c++) pos[j * 3 + c] += pos[p * 3 + c];
      }
    }
    for (var e = 0; e < d.ends.length; e++) {
      var jj = d.ends[e][0], k = (J + e) * 3;
      qrot(glob, jj * 4, d.ends[e], 1, pos, k);
      for (c = 0; c < 3; c++) pos[k + c] += pos[jj * 3 + c];
    }
    return pos;
  }

  function Viewer(root, d) {
    var self = this;
    this.d = d;
    this.J = d.joints.length;
    this.idx = [];
    d.windows.forEach(function (w) { for (var f = w[0]; f < w[1]; f++) self.idx.push(f); });
    this.N = this.idx.length;
    this.before = f32(d.before);
    this.after = f32(d.after_full);
    if (!this.after) {
      // The cleaned rotations: the input's, with the changed cells replaced.
      this.after = new Float32Array(this.before);
      var cells = i32(d.after_cells), q = f32(d.after_quats);
      for (var i = 0; i < cells.length; i++)
        for (var c = 0; c < 4; c++) this.after[cells[i] * 4 + c] = q[i * 4 + c];
    }
    this.root = f32(d.root);
    this.offsets = d.offsets;
    this.codes = d.codes;
    this.cur = 0;
    this.playing = false;
    this.yaw = d.yaw;
    this.spans = d.spans;
    // Per frame: the strongest correction code (corrected 1, novel corrected 3, unresolved 4)
    // and whether any cell is novel.
    this.frameFix = new Uint8Array(this.N);
    this.frameNovel = new Uint8Array(this.N);
    for (i = 0; i < this.N; i++)
      for (var j = 0; j < this.J; j++) {
        var k = this.code(i, j);
        if (k === 2 || k === 3) this.frameNovel[i] = 1;
        if (k !== 2) this.frameFix[i] = Math.max(this.frameFix[i], k);
      }
    this.build(root);
    this.measure();
    // Open on the first flagged span: that is what the user came to see.
    if (this.spans.length) this.cur = this.at(this.spans[0][0]);
    this.draw();
  }

  Viewer.prototype.code = function (i, j) { return this.codes.charCodeAt(i * this.J + j) - 48; };

  Viewer.prototype.frameCodes = function (i) {
    var out = [];
    for (var j = 0; j < this.J; j++) out.push(this.code(i, j));
    return out;
  };

  Viewer.prototype.build = function (root) {
    var self = this;
    var canvas = document.createElement("canvas");
    var ratio = window.devicePixelRatio || 1;
    this.W = Math.max(640, Math.min(1060, root.clientWidth || 1000));
    this.H = PANEL_H + TIMELINE_H;
    canvas.width = this.W * ratio;
    canvas.height = this.H * ratio;
    canvas.style.width = this.W + "px";
    canvas.style.height = this.H + "px";
    canvas.tabIndex = 0;
    this.ctx = canvas.getContext("2d");
    this.ctx.scale(ratio, ratio);
    this.canvas = canvas;
    var bar = document.createElement("div");
    bar.className = "controls";
    function button(text, title, fn) {
      var b = document.createElement("button");
      b.type = "button";
      b.textContent = text;
      b.title = title;
      b.addEventListener("click", fn);
      bar.appendChild(b);
      return b;
    }
    button("\u00AB previous span", "previous corrected or novel span (p)", function () { self.jump(-1); });
    this.playButton = button("\u25B6 play", "play / pause (space)", function () { self.toggle(); });
    button("next span \u00BB", "next corrected or novel span (n)", function () { self.jump(1); });
    var slider = document.createElement("input");
    slider.type = "range";
    slider.min = 0;
    slider.max = Math.max(0, this.N - 1);
    slider.value = 0;
    slider.addEventListener("input", function () { self.seek(parseInt(slider.value, 10)); });
    bar.appendChild(slider);
    this.slider = slider;
    var speed = document.createElement("select");
    [0.25, 0.5, 1].forEach(function (s) {
      var o = document.createElement("option");
      o.value = s;
      o.textContent = s + "\u00D7";
      if (s === 1) o.selected = true;
      speed.appendChild(o);
    });
    speed.title = "playback speed";
    bar.appendChild(speed);
    this.speed = speed;
    this.info = document.createElement("div");
    this.info.className = "frame-info";
    root.appendChild(canvas);
    root.appendChild(bar);
    root.appendChild(this.info);

    var dragX = null;
    canvas.addEventListener("mousedown", function (e) {
      var y = e.offsetY;
      if (y > PANEL_H) { self.seekTimeline(e.offsetX); dragX = null; } else dragX = e.clientX;
    });
    window.addEventListener("mouseup", function () { dragX = null; });
    window.addEventListener("mousemove", function (e) {
      if (dragX === null) return;
      self.yaw += (e.clientX - dragX) * 0.01;
      dragX = e.clientX;
      self.draw();
    });
    canvas.addEventListener("keydown", function (e) {
      var k = e.key;
      if (k === " ") self.toggle();
      else if (k === "ArrowRight") self.seek(self.cur + 1);
      else if (k === "ArrowLeft") self.seek(self.cur - 1);
      else if (k === "n") self.jump(1);
      else if (k === "p") self.jump(-1);
      else return;
      e.preventDefault();
    });
  };

  // Positions of every embedded frame, both sides, then one scale that fits them all. The
  // figure follows the root across the floor; it follows it up and down too when the take
  // travels vertically (a climb) much more than the body is tall.
  Viewer.prototype.measure = function () {
    var d = this.d, up = d.up, h = [0, 1, 2].filter(function (a) { return a !== up; });
    this.h = h;
    this.pos = { before: [], after: [] };
    var lo = Infinity, hi = -Infinity, reach = 0, tall = 0, above = 0, below = 0;
    var rootJ = d.parents.indexOf(-1);
    for (var side in this.pos) {
      var quats = this[side];
      if (!quats) continue;
      for (var i = 0; i < this.N; i++) {
        var p = fk(d, quats, i, this.root), flo = Infinity, fhi = -Infinity, rv = p[rootJ * 3 + up];
        this.pos[side].push(p);
        for (var k = 0; k < p.length / 3; k++) {
          var v = p[k * 3 + up];
          if (!isFinite(v)) continue;
          flo = Math.min(flo, v);
          fhi = Math.max(fhi, v);
          if (isFinite(rv)) { above = Math.max(above, v - rv); below = Math.max(below, rv - v); }
          var a = p[k * 3 + h[0]] - p[rootJ * 3 + h[0]], b = p[k * 3 + h[1]] - p[rootJ * 3 + h[1]];
          if (isFinite(a + b)) reach = Math.max(reach, Math.sqrt(a * a + b * b));
        }
        if (isFinite(flo)) { lo = Math.min(lo, flo); hi = Math.max(hi, fhi); tall = Math.max(tall, fhi - flo); }
      }
    }
    if (!isFinite(lo)) { lo = -1; hi = 1; }
    this.follow = hi - lo > 1.5 * tall;
    if (this.follow) { lo = -below; hi = above; }
    this.lo = lo;
    this.hi = hi;
    this.rootJ = rootJ;
    var panelW = this.W / 2;
    this.scale = Math.min((panelW - 40) / Math.max(2 * reach, 1e-9),
                          (PANEL_H - 60) / Math.max(hi - lo, 1e-9));
  };

  Viewer.prototype.project = function (p, k, ox) {
    var h = this.h, r = this.rootJ * 3, up = this.d.up;
    var a = p[k * 3 + h[0]] - p[r + h[0]], b = p[k * 3 + h[1]] - p[r + h[1]];
    var c = Math.cos(this.yaw), s = Math.sin(this.yaw);
    // Right-handed axes, camera on the third axis (+Z when Y is up, -Y when Z is up).
    var x = c * a - s * b;
    var y = p[k * 3 + up] - (this.follow ? p[r + up] : 0);
    return [ox + this.W / 4 + x * this.scale, PANEL_H - 30 - (y - this.lo) * this.scale];
  };

  Viewer.prototype.drawPanel = function (side, ox, title) {
    var ctx = this.ctx, d = this.d, J = this.J;
    ctx.fillStyle = "#222";
    ctx.font = "14px sans-serif";
    ctx.fillText(title, ox + 12, 20);
    var list = this.pos[side];
    if (!list.length) {
      ctx.fillStyle = "#888";
      ctx.fillText(side === "before" ? "input not found: nothing to draw" : "no data", ox + 12, 44);
      return;
    }
    var p = list[this.cur], codes = this.frameCodes(this.cur);
    if (!this.follow) {  // the floor: the lowest point of the take
      ctx.strokeStyle = "#ddd";
      ctx.lineWidth = 1;
      ctx.beginPath();
      ctx.moveTo(ox + 10, PANEL_H - 30);
      ctx.lineTo(ox + this.W / 2 - 10, PANEL_H - 30);
      ctx.stroke();
    }
    ctx.lineCap = "round";
    var self = this;
    function bone(from, to, code) {
      var a = self.project(p, from, ox), b = self.project(p, to, ox);
      if (!isFinite(a[0] + a[1] + b[0] + b[1])) return;
      ctx.strokeStyle = code ? COLOURS[code] : BONE;
      ctx.lineWidth = code ? 5 : 3;
      ctx.beginPath();
      ctx.moveTo(a[0], a[1]);
      ctx.lineTo(b[0], b[1]);
      ctx.stroke();
    }
    // A bone turns with its parent joint's rotation: it takes that joint's flag colour.
    for (var j = 0; j < J; j++) if (d.parents[j] >= 0) bone(d.parents[j], j, codes[d.parents[j]]);
    for (var e = 0; e < d.ends.length; e++) bone(d.ends[e][0], J + e, codes[d.ends[e][0]]);
    for (j = 0; j < J; j++) {
      var q = this.project(p, j, ox);
      if (!isFinite(q[0] + q[1])) continue;
      ctx.fillStyle = codes[j] ? COLOURS[codes[j]] : "#333";
      ctx.beginPath();
      ctx.arc(q[0], q[1], codes[j] ? 5 : 2.5, 0, 2 * Math.PI);
      ctx.fill();
    }
  };

  // Two lanes: corrections (corrected, unresolved) above, novel motion below, so a glitch
  // corrected inside a long novel stretch still shows.
  Viewer.prototype.drawTimeline = function () {
    var ctx = this.ctx, y0 = PANEL_H + 6, h = (TIMELINE_H - 14) / 2, W = this.W, N = this.N;
    ctx.fillStyle = "#f2f2f2";
    ctx.fillRect(0, y0, W, 2 * h);
    for (var i = 0; i < N; i++) {
      var fix = this.frameFix[i], nov = this.frameNovel[i], x = i * W / N, w = Math.max(1, W / N);
      if (fix) { ctx.fillStyle = COLOURS[fix]; ctx.fillRect(x, y0, w, h); }
      if (nov) { ctx.fillStyle = COLOURS[2]; ctx.fillRect(x, y0 + h, w, h); }
    }
    // Frames left out between embedded windows: a black tick.
    ctx.fillStyle = "#000";
    for (i = 1; i < N; i++) if (this.idx[i] !== this.idx[i - 1] + 1) ctx.fillRect(i * W / N - 1, y0 - 3, 2, 2 * h + 6);
    ctx.fillRect((this.cur + 0.5) * W / N - 1, y0 - 4, 2, 2 * h + 8);
  };

  Viewer.prototype.draw = function () {
    var ctx = this.ctx;
    ctx.clearRect(0, 0, this.W, this.H);
    this.drawPanel("before", 0, "before (input)");
    this.drawPanel("after", this.W / 2, "after (cleaned)");
    ctx.strokeStyle = "#ccc";
    ctx.beginPath();
    ctx.moveTo(this.W / 2, 8);
    ctx.lineTo(this.W / 2, PANEL_H - 8);
    ctx.stroke();
    this.drawTimeline();
    var f = this.idx[this.cur], codes = this.frameCodes(this.cur), groups = {};
    for (var j = 0; j < this.J; j++) {
      if (!codes[j]) continue;
      var label = this.d.joints[j], turn = this.change(this.cur, j);
      if (turn !== null) label += " " + turn.toFixed(1) + "\u00B0";
      (groups[NAMES[codes[j]]] = groups[NAMES[codes[j]]] || []).push(label);
    }
    var text = "frame " + f + " / " + (this.d.n_frames - 1) + " (" + (f * this.d.frame_time).toFixed(2) + " s)";
    var parts = Object.keys(groups).map(function (k) { return k + ": " + groups[k].join(", "); });
    this.info.textContent = text + (parts.length ? " \u2014 " + parts.join("; ") : " \u2014 no flagged joint");
    this.slider.value = this.cur;
  };

  // Degrees between the input's and the cleaned rotation of one cell (null without an input).
  Viewer.prototype.change = function (i, j) {
    if (!this.before) return null;
    var k = (i * this.J + j) * 4, dot = 0;
    for (var c = 0; c < 4; c++) dot += this.before[k + c] * this.after[k + c];
    if (!isFinite(dot)) return null;
    return 2 * Math.acos(Math.min(1, Math.abs(dot))) * 180 / Math.PI;
  };

  Viewer.prototype.seek = function (i) {
    this.cur = Math.max(0, Math.min(this.N - 1, i));
    this.draw();
  };

  Viewer.prototype.seekTimeline = function (x) { this.seek(Math.floor(x / this.W * this.N)); };

  // Embedded index of a take frame (the first embedded frame at or after it).
  Viewer.prototype.at = function (frame) {
    for (var i = 0; i < this.N; i++) if (this.idx[i] >= frame) return i;
    return this.N - 1;
  };

  Viewer.prototype.jump = function (dir) {
    var f = this.idx[this.cur], target = null;
    for (var s = 0; s < this.spans.length; s++) {
      var start = this.spans[dir > 0 ? s : this.spans.length - 1 - s][0];
      if ((dir > 0 && start > f) || (dir < 0 && start < f)) { target = start; break; }
    }
    if (target === null) target = this.spans.length ? this.spans[dir > 0 ? 0 : this.spans.length - 1][0] : 0;
    this.seek(this.at(target));
  };

  Viewer.prototype.toggle = function () {
    var self = this;
    this.playing = !this.playing;
    this.playButton.textContent = this.playing ? "pause" : "\u25B6 play";
    if (!this.playing) return;
    var last = null, acc = 0;
    function step(t) {
      if (!self.playing) return;
      if (last !== null) acc += (t - last) / 1000 * parseFloat(self.speed.value);
      last = t;
      var n = Math.floor(acc / self.d.frame_time);
      if (n > 0) {
        acc -= n * self.d.frame_time;
        self.seek((self.cur + n) % self.N);
      }
      window.requestAnimationFrame(step);
    }
    window.requestAnimationFrame(step);
  };

  function start() {
    var status = document.getElementById("script-status");
    var blocks = document.querySelectorAll("script.viewer-data");
    var made = 0;
    for (var i = 0; i < blocks.length; i++) {
      var d = JSON.parse(blocks[i].textContent);
      var host = document.getElementById(blocks[i].getAttribute("data-for"));
      var v = new Viewer(host.querySelector(".stage") || host, d);
      // The first embedded frame after cleaning, for a check against the report's own kinematics.
      var p = v.pos.after[0] || v.pos.before[0];
      host.setAttribute("data-fk-first", JSON.stringify(Array.prototype.map.call(p, function (x) {
        return isFinite(x) ? Math.round(x * 1e6) / 1e6 : null;
      })));
      host.querySelectorAll("button.span-link").forEach(function (b) {
        b.addEventListener("click", function () { v.seek(v.at(parseInt(b.getAttribute("data-frame"), 10))); });
      });
      made++;
    }
    if (status) status.textContent = "viewers ready: " + made;
    document.body.setAttribute("data-viewers", "ok " + made);
  }

  window.addEventListener("error", function (e) {
    var status = document.getElementById("script-status");
    if (status) status.textContent = "script error: " + e.message;
    document.body.setAttribute("data-viewers", "error");
  });
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
