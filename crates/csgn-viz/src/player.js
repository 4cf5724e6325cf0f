// The csgn-viz sequence player: reads the JSON in #csgn-data and plays it on the canvas #view.
(function () {
  'use strict';
  var errors = [];
  var statusEl = document.getElementById('status');
  function report(extra) {
    statusEl.setAttribute('data-errors', String(errors.length));
    if (errors.length) { statusEl.setAttribute('data-error-text', errors.join(' | ')); }
    if (extra) { for (var k in extra) { statusEl.setAttribute(k, String(extra[k])); } }
  }
  window.addEventListener('error', function (e) { errors.push(String(e.message)); report(); });

  var data = JSON.parse(document.getElementById('csgn-data').textContent);
  var canvas = document.getElementById('view');
  var ctx = canvas.getContext('2d');
  var LABEL = 18;
  var W = data.panel_width, H = data.panel_height, dpr = 1;
  var nPanels = data.panels.length;
  var cols = data.columns, rows = Math.ceil(nPanels / cols);

  // Panel size: the option's, or (fit_window) the largest with its aspect ratio that fits the window's
  // width and the height below the controls, at least 120 pixels wide (or the option's width if
  // smaller). The canvas holds devicePixelRatio pixels per CSS pixel, so it stays sharp.
  function layout() {
    var w = data.panel_width, h = data.panel_height;
    if (data.fit_window) {
      var style = window.getComputedStyle(document.body);
      var margins = parseFloat(style.marginLeft) + parseFloat(style.marginRight);
      var availW = document.documentElement.clientWidth - margins - 2;
      var top = canvas.getBoundingClientRect().top + window.scrollY;
      var availH = window.innerHeight - top - parseFloat(style.marginBottom) - 2;
      var k = Math.min(availW / (cols * w), (availH / rows - LABEL) / h);
      if (!(k > 0)) { k = 0; }
      var minW = Math.min(120, data.panel_width);
      w = Math.max(minW, Math.floor(w * k));
      h = Math.max(1, Math.round(w * data.panel_height / data.panel_width));
    }
    W = w; H = h;
    dpr = window.devicePixelRatio || 1;
    canvas.style.width = (cols * W) + 'px';
    canvas.style.height = (rows * (H + LABEL)) + 'px';
    canvas.width = Math.round(cols * W * dpr);
    canvas.height = Math.round(rows * (H + LABEL) * dpr);
  }
  layout();
  var nFrames = 0;
  data.panels.forEach(function (p) { nFrames = Math.max(nFrames, p.frames.length); });

  var playBtn = document.getElementById('play');
  var scrub = document.getElementById('scrub');
  var speedSel = document.getElementById('speed');
  var orbitBox = document.getElementById('orbit');
  var frameLabel = document.getElementById('frame-label');
  scrub.max = String(nFrames - 1);

  var state = { frame: 0, playing: true, az: data.azimuth, el: data.elevation, drawn: 0 };

  function basis() {
    var a = state.az * Math.PI / 180, e = state.el * Math.PI / 180;
    var w = [Math.sin(a) * Math.cos(e), Math.sin(e), Math.cos(a) * Math.cos(e)];
    var r = [Math.cos(a), 0, -Math.sin(a)];
    var u = [w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0]];
    return [r, u, w];
  }

  // Per panel, one scale for every angle, fitted at the starting angle: the figure's reach from its
  // centre (half_extent, over every frame) fills 92% of the panel; orbiting keeps the scale and the
  // panel clips what turns past its edge. Without a reach (a single point) its bounding sphere fills 90%
  // of the smaller side. A panel that follows its root subtracts the followed centre of each frame
  // first (track).
  function viewOf(panel) {
    var radius = panel.radius, eye = data.perspective > 0 ? data.perspective * radius : 0;
    var hx = panel.half_extent[0], hy = panel.half_extent[1];
    var scale;
    if (hx > 0 && hy > 0) {
      scale = 0.46 * Math.min(W / hx, H / hy);
    } else {
      var reach = eye > 0 ? radius * eye / (eye - radius) : radius;
      scale = 0.45 * Math.min(W, H) / reach;
    }
    return { eye: eye, scale: scale, centre: panel.centre };
  }

  function project(x, y, z, b, v, c) {
    var eye = v.eye, scale = v.scale;
    var d0 = x - c[0] - v.centre[0], d1 = y - c[1] - v.centre[1], d2 = z - c[2] - v.centre[2];
    var px = b[0][0] * d0 + b[0][1] * d1 + b[0][2] * d2;
    var py = b[1][0] * d0 + b[1][1] * d1 + b[1][2] * d2;
    var pz = b[2][0] * d0 + b[2][1] * d1 + b[2][2] * d2;
    if (eye > 0) {
      var depth = eye - pz;
      if (depth <= 1e-9 * eye) { return null; }
      px = px * eye / depth; py = py * eye / depth;
    }
    return [W / 2 + scale * px, H / 2 - scale * py];
  }

  function draw() {
    var b = basis();
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = '#ffffff';
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    ctx.font = '12px sans-serif';
    ctx.textBaseline = 'top';
    data.panels.forEach(function (panel, idx) {
      var ox = (idx % cols) * W, oy = Math.floor(idx / cols) * (H + LABEL);
      var k = Math.min(state.frame, panel.frames.length - 1);
      ctx.fillStyle = '#141414';
      ctx.fillText(panel.frame_labels ? panel.label + ': ' + panel.frame_labels[k] : panel.label, ox + 4, oy + 3);
      ctx.fillStyle = '#969696';
      ctx.fillRect(ox, oy + LABEL - 1, W, 1);
      var f = panel.frames[k];
      var v = viewOf(panel);
      var c = panel.track ? [panel.track[3 * k], panel.track[3 * k + 1], panel.track[3 * k + 2]] : [0, 0, 0];
      var pts = [];
      for (var j = 0; j < panel.n_joints; j++) {
        var x = f[3 * j], y = f[3 * j + 1], z = f[3 * j + 2];
        var p = (x === null || y === null || z === null) ? null : project(x, y, z, b, v, c);
        pts.push(p ? [p[0] + ox, p[1] + oy + LABEL] : null);
      }
      ctx.save();
      ctx.beginPath();
      ctx.rect(ox, oy + LABEL, W, H);
      ctx.clip();
      ctx.strokeStyle = panel.colour;
      ctx.fillStyle = panel.colour;
      ctx.lineWidth = Math.max(1.5, Math.min(5, Math.min(W, H) / 80));
      ctx.lineCap = 'round';
      panel.edges.forEach(function (e) {
        var a = pts[e[0]], c = pts[e[1]];
        if (a && c) { ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(c[0], c[1]); ctx.stroke(); }
      });
      var jr = Math.max(1.5, Math.min(4, Math.min(W, H) / 100));
      pts.forEach(function (p) {
        if (p) { ctx.beginPath(); ctx.arc(p[0], p[1], jr, 0, 2 * Math.PI); ctx.fill(); }
      });
      ctx.restore();
    });
    scrub.value = String(state.frame);
    frameLabel.textContent = 'frame ' + (state.frame * data.stride + data.first_frame) + ' (' +
      (state.frame + 1) + ' / ' + nFrames + ')';
    state.drawn += 1;
    if (state.drawn === 1) {
      var measured = measure();
      report({
        'data-skeleton-pixels': measured.pixels,
        'data-figure-heights': measured.heights.join(','),
        'data-panel-size': W + 'x' + H,
        'data-views': data.panels.map(function (p) { return p.view; }).join(','),
        'data-ready': 'yes'
      });
    }
  }

  // In the drawing areas (below the label bars): the non-white canvas pixels, and per panel the height
  // in CSS pixels of the box around them (the figure's drawn height). What the headless test checks.
  function measure() {
    var px = ctx.getImageData(0, 0, canvas.width, canvas.height).data;
    var count = 0, heights = [];
    for (var idx = 0; idx < nPanels; idx++) {
      var ox = Math.round((idx % cols) * W * dpr), ow = Math.round(W * dpr);
      var oy = Math.round((Math.floor(idx / cols) * (H + LABEL) + LABEL) * dpr), oh = Math.round(H * dpr);
      var top = -1, bottom = -1;
      for (var y = oy; y < Math.min(oy + oh, canvas.height); y++) {
        for (var x = ox; x < Math.min(ox + ow, canvas.width); x++) {
          var i = 4 * (y * canvas.width + x);
          if (px[i] < 240 || px[i + 1] < 240 || px[i + 2] < 240) {
            count += 1;
            if (top < 0) { top = y; }
            bottom = y;
          }
        }
      }
      heights.push(top < 0 ? 0 : Math.round((bottom - top + 1) / dpr));
    }
    return { pixels: count, heights: heights };
  }

  window.addEventListener('resize', function () { layout(); draw(); });

  function setPlaying(p) { state.playing = p; playBtn.textContent = p ? 'Pause' : 'Play'; }
  playBtn.addEventListener('click', function () { setPlaying(!state.playing); });
  scrub.addEventListener('input', function () { state.frame = parseInt(scrub.value, 10) || 0; draw(); });
  document.addEventListener('keydown', function (e) {
    if (e.code === 'Space') { e.preventDefault(); setPlaying(!state.playing); }
  });

  var drag = null;
  canvas.addEventListener('pointerdown', function (e) {
    drag = { x: e.clientX, y: e.clientY, az: state.az, el: state.el };
    if (canvas.setPointerCapture) { canvas.setPointerCapture(e.pointerId); }
  });
  canvas.addEventListener('pointermove', function (e) {
    if (!drag) { return; }
    state.az = drag.az - (e.clientX - drag.x) * 0.5;
    state.el = Math.max(-89, Math.min(89, drag.el + (e.clientY - drag.y) * 0.5));
    draw();
  });
  function endDrag() { drag = null; }
  canvas.addEventListener('pointerup', endDrag);
  canvas.addEventListener('pointercancel', endDrag);

  var last = null, acc = 0;
  function tick(now) {
    if (last !== null) {
      var dt = Math.min(0.25, (now - last) / 1000);
      var changed = false;
      if (orbitBox.checked && !drag) { state.az += 20 * dt; changed = true; }
      if (state.playing && nFrames > 1) {
        acc += dt * parseFloat(speedSel.value) * data.fps / data.stride;
        var steps = Math.floor(acc);
        if (steps > 0) { acc -= steps; state.frame = (state.frame + steps) % nFrames; changed = true; }
      }
      if (changed) { draw(); }
    }
    last = now;
    window.requestAnimationFrame(tick);
  }
  draw();
  window.requestAnimationFrame(tick);
})();
