/* trunkbot's 3-D page: the trunk as a tapered tube over time, the plan as a ghost, the scene.
   Reads window.TRUNKBOT (written by trunkbot/viz/page.py) and window.THREE (three.min.js).
   World frame as everywhere in trunkbot: x forward, y left, z up, metres.
   URL fragment: #t=SECONDS opens paused at that time; &hide=ghost,trunk,scene hides layers; &view=wrap starts at a wrap's close-up; &ui=0 hides the controls. */
(function () {
  "use strict";
  const D = window.TRUNKBOT;
  const T3 = window.THREE;
  const RING = 32; // vertices around the tube
  const PER_SEGMENT = 8; // tube rings between two joints

  const canvas = document.getElementById("view");
  const renderer = new T3.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  renderer.outputColorSpace = T3.SRGBColorSpace;
  const scene = new T3.Scene();
  scene.background = new T3.Color(0xf4f6f8);
  const cam = D.camera;
  const camera = new T3.PerspectiveCamera(cam.fov_deg, 1, 0.01, 50);
  camera.up.set(0, 0, 1);
  camera.position.set(...cam.position);
  const controls = new T3.OrbitControls(camera, canvas);
  controls.target.set(...cam.target);
  controls.update();
  scene.add(new T3.HemisphereLight(0xffffff, 0x8a8a80, 1.6));
  const sun = new T3.DirectionalLight(0xffffff, 1.6);
  sun.position.set(1.5, 1.0, 3.0);
  scene.add(sun);

  const layers = { trunk: new T3.Group(), ghost: new T3.Group(), scene: new T3.Group() };
  Object.values(layers).forEach((g) => scene.add(g));

  // ---------------------------------------------------------------- the tube
  const nPts = D.radii.length;
  const rings = (nPts - 1) * PER_SEGMENT + 1;

  function tubeGeometry() {
    const g = new T3.BufferGeometry();
    g.setAttribute("position", new T3.BufferAttribute(new Float32Array(rings * RING * 3), 3));
    g.setAttribute("normal", new T3.BufferAttribute(new Float32Array(rings * RING * 3), 3));
    const idx = [];
    for (let i = 0; i < rings - 1; i++) {
      for (let j = 0; j < RING; j++) {
        const a = i * RING + j, b = i * RING + ((j + 1) % RING);
        const c = a + RING, d = b + RING;
        idx.push(a, b, c, b, d, c); // outward-facing (ring order runs n -> b around t)
      }
    }
    g.setIndex(idx);
    return g;
  }

  // Frame k's points as a smooth curve; rings of the flesh radius (linear between joints),
  // carried along by parallel transport so the tube does not twist.
  function updateTube(tube, pts) {
    const curve = new T3.CatmullRomCurve3(pts.map((p) => new T3.Vector3(...p)), false,
                                          "centripetal");
    const pos = tube.geometry.attributes.position.array;
    const nor = tube.geometry.attributes.normal.array;
    let normal = null;
    const tangent = new T3.Vector3(), bin = new T3.Vector3(), v = new T3.Vector3();
    for (let i = 0; i < rings; i++) {
      const u = i / (rings - 1);
      const c = curve.getPoint(u);
      curve.getTangent(u, tangent).normalize();
      if (normal === null) {
        normal = new T3.Vector3(1, 0, 0);
        if (Math.abs(tangent.dot(normal)) > 0.9) normal.set(0, 1, 0);
      }
      normal.sub(v.copy(tangent).multiplyScalar(normal.dot(tangent))).normalize();
      bin.crossVectors(tangent, normal).normalize();
      const f = u * (nPts - 1), k = Math.min(Math.floor(f), nPts - 2), s = f - k;
      const r = (D.radii[k] * (1 - s) + D.radii[k + 1] * s) * tube.userData.scale;
      for (let j = 0; j < RING; j++) {
        const a = (2 * Math.PI * j) / RING;
        v.copy(normal).multiplyScalar(Math.cos(a)).addScaledVector(bin, Math.sin(a));
        const o = 3 * (i * RING + j);
        nor[o] = v.x; nor[o + 1] = v.y; nor[o + 2] = v.z;
        pos[o] = c.x + r * v.x; pos[o + 1] = c.y + r * v.y; pos[o + 2] = c.z + r * v.z;
      }
    }
    tube.geometry.attributes.position.needsUpdate = true;
    tube.geometry.attributes.normal.needsUpdate = true;
    tube.geometry.computeBoundingSphere();
    tube.userData.caps[0].position.set(...pts[0]);
    tube.userData.caps[1].position.set(...pts[pts.length - 1]);
  }

  // scale: the ghost is a shade wider than the trunk, a haze around it where the servos
  // followed the plan (equal surfaces would flicker through each other)
  function makeTube(material, group, scale) {
    const tube = new T3.Mesh(tubeGeometry(), material);
    tube.userData.scale = scale;
    const caps = [0, nPts - 1].map((k) => {
      const m = new T3.Mesh(new T3.SphereGeometry(D.radii[k] * 0.985 * scale, 32, 20), material);
      group.add(m);
      return m;
    });
    tube.userData.caps = caps;
    group.add(tube);
    return tube;
  }

  const flesh = new T3.MeshStandardMaterial({ color: 0xa3a29e, roughness: 0.8 });
  const trunk = makeTube(flesh, layers.trunk, 1.0);
  const base = new T3.Mesh(new T3.BoxGeometry(0.03, 0.03, 0.03),
                           new T3.MeshLambertMaterial({ color: 0x222222 }));
  base.position.set(...D.points[0][0]);
  layers.trunk.add(base);
  let ghost = null;
  if (D.ghost) {
    ghost = makeTube(new T3.MeshLambertMaterial({ color: 0x4c78a8, transparent: true,
                                                  opacity: 0.18, depthWrite: false }),
                     layers.ghost, 1.06);
  }

  // ---------------------------------------------------------------- the gripper
  let fingers = null;
  if (D.gripper) {
    const mat = new T3.MeshLambertMaterial({ color: 0x333333 });
    fingers = [0, 1].map(() => {
      const m = new T3.Mesh(new T3.BoxGeometry(0.006, 0.012, D.gripper.finger_m), mat);
      layers.trunk.add(m);
      return m;
    });
  }

  function updateGripper(k) {
    if (!fingers) return;
    const R = D.gripper.tip_frames[k]; // rows of the 3x3 frame, columns are its axes
    const tip = D.points[k][nPts - 1];
    const open = D.gripper.opening_rad ? D.gripper.opening_rad[k] : D.gripper.open_rad;
    const ax = (c) => new T3.Vector3(R[0][c], R[1][c], R[2][c]);
    const x = ax(0), z = ax(2);
    const m = new T3.Matrix4().makeBasis(ax(0), ax(1), ax(2));
    fingers.forEach((f, side) => {
      const sgn = side ? 1 : -1;
      const spread = Math.sin(open / 2) * D.gripper.finger_m;
      f.quaternion.setFromRotationMatrix(m);
      f.position.set(...tip).addScaledVector(z, D.radii[nPts - 1] + D.gripper.finger_m / 2)
        .addScaledVector(x, sgn * (0.008 + spread / 2));
    });
  }

  // ---------------------------------------------------------------- the scene
  function label(text, at, color) {
    const c = document.createElement("canvas");
    c.width = 256; c.height = 64;
    const g = c.getContext("2d");
    g.font = "28px sans-serif"; g.fillStyle = color; g.textBaseline = "middle";
    g.fillText(text, 4, 32);
    const tex = new T3.CanvasTexture(c);
    tex.colorSpace = T3.SRGBColorSpace;
    const s = new T3.Sprite(new T3.SpriteMaterial({ map: tex, depthTest: false,
                                                    sizeAttenuation: false }));
    s.scale.set(0.14, 0.035, 1); // a fixed size on screen, whatever the zoom
    s.center.set(0, 0.5);
    s.position.set(...at);
    layers.scene.add(s);
    return s;
  }

  if (D.table) {
    const top = D.table.top_z_m;
    const edge = D.table.edge_x_m === null ? D.bounds.lo[0] - 0.3 : D.table.edge_x_m;
    const far = D.bounds.hi[0] + 0.15, thick = 0.03;
    const ylo = D.bounds.lo[1] - 0.1, yhi = D.bounds.hi[1] + 0.1, wide = yhi - ylo;
    const box = new T3.Mesh(new T3.BoxGeometry(far - edge, wide, thick),
                            new T3.MeshLambertMaterial({ color: 0x9ccf9c }));
    box.position.set((edge + far) / 2, (ylo + yhi) / 2, top - thick / 2);
    layers.scene.add(box);
    if (D.table.edge_x_m !== null) {
      const pts = [new T3.Vector3(edge, ylo, top + 0.001), new T3.Vector3(edge, yhi, top + 0.001)];
      layers.scene.add(new T3.Line(new T3.BufferGeometry().setFromPoints(pts),
                                   new T3.LineBasicMaterial({ color: 0x1f6f1f })));
      label("table edge", [edge, ylo + 0.02, top + 0.01], "#1f6f1f");
    }
  }
  D.head.forEach((h) => {
    const m = new T3.Mesh(new T3.SphereGeometry(h.radius_m, 32, 20),
                          new T3.MeshStandardMaterial({ color: 0xc9b8a8, roughness: 0.9,
                                                        transparent: true, opacity: 0.55 }));
    m.position.set(...h.center_m);
    layers.scene.add(m);
  });
  if (D.mouth) {
    const m = new T3.Mesh(new T3.SphereGeometry(0.012, 16, 12),
                          new T3.MeshLambertMaterial({ color: 0x9467bd }));
    m.position.set(...D.mouth);
    layers.scene.add(m);
    label("mouth", [D.mouth[0], D.mouth[1] + 0.02, D.mouth[2] + 0.02], "#6a3d9a");
  }
  const itemMeshes = D.items.map((it) => {
    const geo = it.length_m > 0 ?
      new T3.CapsuleGeometry(Math.max(it.radius_m, 0.004), it.length_m, 8, 16) :
      new T3.SphereGeometry(Math.max(it.radius_m, 0.008), 32, 20);
    const mesh = new T3.Mesh(geo, new T3.MeshStandardMaterial({ color: it.color, roughness: 0.6,
                                                               transparent: true }));
    layers.scene.add(mesh);
    return mesh;
  });
  const yAxis = new T3.Vector3(0, 1, 0); // CapsuleGeometry's own axis

  function updateItems(k, t) {
    D.items.forEach((it, i) => {
      const m = itemMeshes[i];
      const p = it.path[Math.min(k, it.path.length - 1)];
      m.position.set(...p);
      if (it.axis) {
        const a = it.axis[Math.min(k, it.axis.length - 1)];
        m.quaternion.setFromUnitVectors(yAxis, new T3.Vector3(...a).normalize());
      }
      const eaten = it.eaten_s !== null && t >= it.eaten_s;
      m.material.opacity = eaten ? 0.35 : 1.0;
    });
  }

  // ---------------------------------------------------------------- time
  const times = D.times;
  const t0 = times[0], t1 = times[times.length - 1];
  const slider = document.getElementById("time");
  const playBtn = document.getElementById("play");
  const speedSel = document.getElementById("speed");
  const readout = document.getElementById("readout");
  slider.min = t0; slider.max = t1; slider.step = Math.max((t1 - t0) / 2000, 0.001);
  let t = t0, playing = times.length > 1, last = null;

  function frameAt(tt) {
    let lo = 0, hi = times.length - 1;
    while (lo < hi) { const mid = (lo + hi) >> 1; if (times[mid] < tt - 1e-9) lo = mid + 1; else hi = mid; }
    return lo;
  }
  function phaseAt(tt) {
    const p = D.phases.find((q) => q.start_s - 1e-9 <= tt && tt <= q.end_s + 1e-9);
    return p ? p.name : "";
  }

  function show(tt) {
    t = Math.min(Math.max(tt, t0), t1);
    const k = frameAt(t);
    updateTube(trunk, D.points[k]);
    if (ghost) updateTube(ghost, D.ghost[k]);
    updateItems(k, t);
    updateGripper(k);
    slider.value = t;
    const lab = D.labels && D.labels.length ? D.labels[k] : phaseAt(t);
    readout.textContent = `t = ${t.toFixed(2)} s  ${lab}`;
    draw();
  }

  function resize() {
    const w = window.innerWidth, h = window.innerHeight;
    renderer.setSize(w, h, false);
    canvas.style.width = w + "px"; canvas.style.height = h + "px";
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  }
  function draw() { renderer.render(scene, camera); }

  function tick(now) {
    if (playing && last !== null) {
      const next = t + ((now - last) / 1000) * parseFloat(speedSel.value);
      if (next >= t1) { playing = false; playBtn.textContent = "play"; }
      show(Math.min(next, t1));
    }
    last = now;
    requestAnimationFrame(tick);
  }

  // the phases on the timeline, under the slider
  const bar = document.getElementById("phases");
  const palette = ["#4c78a8", "#f58518", "#54a24b", "#b279a2", "#e45756", "#72b7b2", "#9d755d"];
  D.phases.forEach((p, i) => {
    const span = document.createElement("div");
    span.className = "phase";
    span.style.left = (100 * (p.start_s - t0) / Math.max(t1 - t0, 1e-9)) + "%";
    span.style.width = (100 * (p.end_s - p.start_s) / Math.max(t1 - t0, 1e-9)) + "%";
    span.style.background = palette[i % palette.length];
    span.textContent = p.name;
    span.title = `${p.name}: ${p.start_s.toFixed(2)}–${p.end_s.toFixed(2)} s`;
    span.onclick = () => { playing = false; playBtn.textContent = "play"; show(p.start_s); };
    bar.appendChild(span);
  });
  (D.events || []).forEach((e) => {
    const mark = document.createElement("div");
    mark.className = "event";
    mark.style.left = (100 * (e.t_s - t0) / Math.max(t1 - t0, 1e-9)) + "%";
    mark.title = `${e.t_s.toFixed(2)} s: ${e.text}`;
    bar.appendChild(mark);
  });

  function lookFrom(c) {
    camera.position.set(...c.position);
    controls.target.set(...c.target);
    controls.update();
  }

  function applyHash() {
    const params = new URLSearchParams(window.location.hash.replace(/^#/, ""));
    if (params.get("view") === "wrap" && D.wrap_camera) lookFrom(D.wrap_camera);
    const ui = params.get("ui") === "0" ? "none" : "";  // a clean picture: no controls
    ["title", "help", "panel", "plots"].forEach((id) => {
      const el = document.getElementById(id);
      if (el) el.style.display = ui;
    });
    const hidden = (params.get("hide") || "").split(",");
    Object.entries(layers).forEach(([name, g]) => { g.visible = !hidden.includes(name); });
    ["trunk", "ghost", "scene"].forEach((name) => {
      const box = document.getElementById("show-" + name);
      if (box) box.checked = layers[name].visible;
    });
    if (params.has("t")) {
      playing = false;
      playBtn.textContent = "play";
      show(parseFloat(params.get("t")) || 0);
    } else {
      show(t);
    }
  }

  slider.addEventListener("input", () => { playing = false; playBtn.textContent = "play"; show(parseFloat(slider.value)); });
  playBtn.addEventListener("click", () => {
    if (!playing && t >= t1) t = t0;
    playing = !playing;
    playBtn.textContent = playing ? "pause" : "play";
  });
  ["trunk", "ghost", "scene"].forEach((name) => {
    const box = document.getElementById("show-" + name);
    if (box) box.addEventListener("change", () => { layers[name].visible = box.checked; draw(); });
  });
  if (!D.ghost) document.getElementById("ghost-label").style.display = "none";
  const wrapBtn = document.getElementById("view-wrap");
  if (!D.wrap_camera) wrapBtn.style.display = "none";
  wrapBtn.addEventListener("click", () => { lookFrom(D.wrap_camera); draw(); });
  document.getElementById("view-all").addEventListener("click", () => { lookFrom(D.camera); draw(); });
  controls.addEventListener("change", draw);
  window.addEventListener("resize", () => { resize(); draw(); });
  window.addEventListener("hashchange", applyHash);
  resize();
  if (window.location.hash) applyHash(); else show(t0);
  playBtn.textContent = playing ? "pause" : "play";
  document.body.dataset.ready = "1";
  requestAnimationFrame(tick);
})();
