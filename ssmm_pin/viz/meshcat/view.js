// ssmm_pin's camera, minimap and legend for a meshcat page (a saved animation or the live view).
//
// Expects the global `viewer` (a MeshCat.Viewer) and `window.SSMM_VIEW` (written by
// ssmm_pin/viz/meshcat/pages.py):
//   robots: [{name, label, color: "#rrggbb", root: "meshcat/<root>", base: "<scene path of the
//             base visual>", extras: [scene paths shown and hidden with the robot]}]
//   bbox: [xmin, ymin, xmax, ymax] of the path [m]; offset: camera offset from the robot [m];
//   follow: follow the robot from the start; solid: the robot drawn solid when there are several
//   (the others are translucent ghosts in their colour; a click on a name in the legend picks).
// The main view follows the robots' centroid (a translation: the user may orbit and zoom while
// it follows); the minimap (bottom left) shows the whole path from above, each robot as a disc.
(function () {
  "use strict";
  const cfg = window.SSMM_VIEW;
  const THREE = MeshCat.THREE;
  const v = viewer;
  const INSET = 0.3; // minimap side / the window's smaller side
  const MINIMAP_LAYER = 1;
  const state = { follow: !!cfg.follow, last: null, solid: null };
  const GHOST_OPACITY = 0.3; // of a ghost's material

  // Live updates: one set_transform per link visual, then a commit (the property ssmm_commit on
  // <root>/commit). A frame drawn between two links' transforms shows a torn robot (a wheel half
  // a metre from its axle: the runs outpace the view's updates, and a loaded machine spreads one
  // update's messages over several frames), so a robot's transforms are held until its commit.
  const handle = v.handle_command.bind(v);
  const held = new Map(); // robot root -> its transforms since its last commit
  const committing = new Set(); // roots whose updates end with a commit (live ones)
  v.handle_command = function (cmd) {
    const r = cmd.path ? cfg.robots.find((x) => cmd.path.startsWith("/" + x.root + "/")) : undefined;
    if (r && cmd.type === "set_property" && cmd.property === "ssmm_commit") {
      committing.add(r.root);
      (held.get(r.root) || []).forEach(handle);
      held.delete(r.root);
      followStep(); // the camera moves with the robot, not a frame later
      return;
    }
    if (r && cmd.type === "set_transform" && committing.has(r.root)) {
      if (!held.has(r.root)) held.set(r.root, []);
      held.get(r.root).push(cmd);
      return;
    }
    handle(cmd);
  };

  function node(path) {
    return v.scene_tree.find(path.split("/").filter((s) => s.length));
  }
  // Positions are in meshcat's frame (z up): the three.js scene is meshcat's frame rotated to y up.
  function scenePosition(path) {
    const p = new THREE.Vector3();
    node(path).object.getWorldPosition(p);
    return v.scene.worldToLocal(p);
  }
  function shown(r) {
    return node(r.root).object.visible;
  }
  function centroid() {
    const rs = cfg.robots.filter(shown);
    const use = rs.length ? rs : cfg.robots;
    const c = new THREE.Vector3();
    use.forEach((r) => c.add(scenePosition(r.base)));
    return c.divideScalar(use.length);
  }
  // The camera's parents (Cameras/default/rotated) stay where meshcat put them; OrbitControls
  // takes its target in the camera's parent frame, so the camera and its target move together.
  function toCameraFrame(p) {
    return v.camera.parent.worldToLocal(v.scene.localToWorld(p.clone()));
  }
  function lookFrom(target, offset) {
    v.scene.updateMatrixWorld(true);
    v.camera.position.copy(toCameraFrame(target.clone().add(offset)));
    v.controls.target.copy(toCameraFrame(target));
    v.controls.update();
    v.set_dirty();
  }
  function shift(from, to) {
    const d = toCameraFrame(to).sub(toCameraFrame(from));
    v.camera.position.add(d);
    v.controls.target.add(d);
    v.controls.update();
  }
  function followView() {
    const c = centroid();
    lookFrom(c, new THREE.Vector3(...cfg.offset));
    state.last = c;
  }
  function wholePath() {
    // Straight above the path's centre, high enough for the field of view to hold the box.
    const [x0, y0, x1, y1] = cfg.bbox;
    const span = Math.max(x1 - x0, (y1 - y0) * 1.4, 2.0);
    const h = (0.6 * span) / Math.tan((v.camera.fov * Math.PI) / 360);
    setFollow(false);
    lookFrom(new THREE.Vector3((x0 + x1) / 2, (y0 + y1) / 2, 0), new THREE.Vector3(0, -0.35 * h, h));
  }
  function setFollow(on) {
    state.follow = !!on;
    state.last = on ? centroid() : null;
    const box = document.getElementById("ssmm-follow");
    if (box) box.checked = state.follow;
  }

  // --- minimap: an orthographic camera over the path's box, discs on a layer only it sees.
  const [bx0, by0, bx1, by1] = cfg.bbox;
  const half = 0.55 * Math.max(bx1 - bx0, by1 - by0, 2.0);
  const mini = new THREE.OrthographicCamera(-half, half, half, -half, 0.1, 1000);
  v.scene.updateMatrixWorld(true);
  const cx = (bx0 + bx1) / 2, cy = (by0 + by1) / 2;
  mini.position.copy(v.scene.localToWorld(new THREE.Vector3(cx, cy, 100)));
  const north = v.scene.localToWorld(new THREE.Vector3(0, 1, 0)).sub(v.scene.localToWorld(new THREE.Vector3()));
  mini.up.copy(north); // meshcat's +y up in the minimap
  mini.lookAt(v.scene.localToWorld(new THREE.Vector3(cx, cy, 0)));
  mini.layers.enable(MINIMAP_LAYER);
  const discs = cfg.robots.map((r) => {
    const m = new THREE.Mesh(
      new THREE.CircleGeometry(0.06 * half, 24),
      new THREE.MeshBasicMaterial({ color: r.color, depthTest: false })
    );
    m.layers.set(MINIMAP_LAYER);
    m.renderOrder = 10;
    v.scene.add(m);
    return m;
  });
  function insetRect() {
    const size = v.renderer.getSize(new THREE.Vector2());
    const side = Math.round(INSET * Math.min(size.x, size.y));
    return { x: 8, y: 8, width: side, height: side }; // from the bottom-left corner [CSS px]
  }
  const render = v.render.bind(v);
  v.render = function () {
    render();
    const r = v.renderer;
    const size = r.getSize(new THREE.Vector2());
    const box = insetRect();
    const autoClear = r.autoClear;
    r.setScissorTest(true);
    r.setScissor(box.x, box.y, box.width, box.height);
    r.setViewport(box.x, box.y, box.width, box.height);
    r.autoClear = true;
    r.render(v.scene, mini);
    r.autoClear = autoClear;
    r.setScissorTest(false);
    r.setViewport(0, 0, size.x, size.y);
  };

  // --- the panel: follow, whole path, one legend row per robot (shown / hidden).
  const panel = document.createElement("div");
  panel.id = "ssmm-panel";
  panel.style.cssText =
    "position:absolute;left:8px;top:8px;z-index:10;background:rgba(255,255,255,0.88);" +
    "font:13px sans-serif;padding:6px 9px;border-radius:4px;line-height:1.6";
  panel.innerHTML =
    '<label title="keep the robot in view (key F)"><input type="checkbox" id="ssmm-follow"> follow robot</label> ' +
    '<button id="ssmm-whole" title="the whole path from above (key W)">whole path</button>' +
    cfg.robots
      .map(
        (r) =>
          `<div><input type="checkbox" checked data-robot="${r.name}" title="show or hide"> ` +
          `<span data-solid="${r.name}" style="cursor:pointer" title="draw it solid, the others as ghosts">` +
          `<span style="display:inline-block;width:11px;height:11px;background:${r.color};` +
          `border-radius:2px"></span> ${r.label}</span></div>`
      )
      .join("") +
    (cfg.robots.length > 1 ? '<div style="color:#555;font-size:11px">click a name: drawn solid</div>' : "");
  document.body.appendChild(panel);
  const frame = document.createElement("div");
  frame.id = "ssmm-minimap";
  frame.style.cssText = "position:absolute;z-index:9;border:1px solid #333;pointer-events:none";
  document.body.appendChild(frame);
  function placeFrame() {
    const b = insetRect();
    frame.style.left = b.x - 1 + "px";
    frame.style.bottom = b.y - 1 + "px";
    frame.style.width = b.width + "px";
    frame.style.height = b.height + "px";
  }
  document.getElementById("ssmm-follow").addEventListener("change", (e) => setFollow(e.target.checked));
  document.getElementById("ssmm-whole").addEventListener("click", wholePath);
  panel.querySelectorAll("input[data-robot]").forEach((box) =>
    box.addEventListener("change", (e) => showRobot(e.target.dataset.robot, e.target.checked))
  );
  panel.querySelectorAll("span[data-solid]").forEach((entry) =>
    entry.addEventListener("click", () => setSolid(entry.dataset.solid))
  );
  window.addEventListener("keydown", (e) => {
    if (e.key === "f" || e.key === "F") setFollow(!state.follow);
    if (e.key === "w" || e.key === "W") wholePath();
  });
  function showRobot(name, on) {
    const r = cfg.robots.find((x) => x.name === name);
    [r.root, ...(r.extras || [])].forEach((p) => (node(p).object.visible = !!on));
    discs[cfg.robots.indexOf(r)].visible = !!on;
    if (state.follow) state.last = centroid();
    v.set_dirty();
  }

  // --- several robots: one solid, the others translucent ghosts in their legend colour. Robots
  // that track alike overlap, and drawn solid together they z-fight into patches of every
  // colour; a ghost writes no depth and is pushed back where it coincides with the solid one.
  function materials(r) {
    const out = [];
    node(r.root + "/visuals").object.traverse((o) => {
      if (o.isMesh) out.push(...(Array.isArray(o.material) ? o.material : [o.material]));
    });
    return out;
  }
  function look(r, ghost) {
    materials(r).forEach((m) => {
      if (m.userData.ssmmGhost === ghost) return;
      if (m.userData.ssmmSaved === undefined) {
        m.userData.ssmmSaved = {
          color: m.color ? m.color.clone() : null,
          opacity: m.opacity,
          transparent: m.transparent,
          depthWrite: m.depthWrite,
          polygonOffset: m.polygonOffset,
          side: m.side,
        };
      }
      const saved = m.userData.ssmmSaved;
      m.userData.ssmmGhost = ghost;
      if (ghost) {
        if (m.color) m.color.set(r.color);
        m.transparent = true;
        m.opacity = GHOST_OPACITY * saved.opacity;
        m.depthWrite = false;
        m.side = THREE.FrontSide; // a double-sided ghost would be drawn twice as dense
        m.polygonOffset = true;
        m.polygonOffsetFactor = 1;
        m.polygonOffsetUnits = 4;
      } else {
        if (saved.color) m.color.copy(saved.color);
        m.transparent = saved.transparent;
        m.opacity = saved.opacity;
        m.depthWrite = saved.depthWrite;
        m.polygonOffset = saved.polygonOffset;
        m.side = saved.side;
      }
      m.needsUpdate = true;
    });
  }
  function applyLooks() {
    // every frame: a live view's links arrive after the page is up
    if (state.solid !== null) cfg.robots.forEach((r) => look(r, r.name !== state.solid));
  }
  function setSolid(name) {
    if (cfg.robots.length < 2 || !cfg.robots.some((r) => r.name === name)) return;
    state.solid = name;
    cfg.robots.forEach((r, i) => (discs[i].renderOrder = r.name === name ? 11 : 10)); // its disc on top
    panel.querySelectorAll("span[data-solid]").forEach((e) => {
      e.style.fontWeight = e.dataset.solid === name ? "bold" : "normal";
    });
    applyLooks();
    v.set_dirty();
  }

  // --- every frame: discs on the robots; in follow mode the rig moves with their centroid.
  function followStep() {
    cfg.robots.forEach((r, i) => {
      const p = scenePosition(r.base);
      discs[i].position.set(p.x, p.y, 0.05);
    });
    if (state.follow) {
      const c = centroid();
      if (state.last) shift(state.last, c);
      state.last = c;
    }
  }
  function tick() {
    requestAnimationFrame(tick);
    placeFrame();
    applyLooks();
    followStep();
    v.set_dirty();
  }

  function start() {
    followView();
    setFollow(state.follow);
    if (cfg.robots.length > 1) setSolid(cfg.solid || cfg.robots[0].name);
    tick();
  }
  // The scene's commands run before this script; the robot's transforms exist once it is drawn.
  requestAnimationFrame(() => requestAnimationFrame(start));

  // One frame of the main view with the named robots' visuals hidden (a PNG data URL), rendered
  // and read within one call so that nothing moves in between (the pixel tests' masks).
  function capture(hide) {
    followStep(); // the robot may have moved since the last frame (the live view's updates)
    const nodes = cfg.robots.filter((r) => hide.includes(r.name)).map((r) => node(r.root + "/visuals").object);
    const saved = nodes.map((o) => o.visible);
    nodes.forEach((o) => (o.visible = false));
    v.render();
    const url = v.renderer.domElement.toDataURL("image/png");
    nodes.forEach((o, i) => (o.visible = saved[i]));
    v.render();
    return url;
  }
  // Per robot, the frame with only that robot's visuals shown ("alone"), and the frame with
  // none ("none"): their difference is where that robot is, even where robots overlap.
  function captureSet() {
    const names = cfg.robots.map((r) => r.name);
    const out = { none: capture(names), alone: {} };
    names.forEach((n) => (out.alone[n] = capture(names.filter((m) => m !== n))));
    return out;
  }

  window.ssmmView = {
    capture,
    captureSet,
    setFollow,
    wholePath,
    followView,
    showRobot,
    setSolid,
    solid: () => state.solid,
    insetRect,
    following: () => state.follow,
    pause: () => v.animator.pause(),
    play: () => v.animator.play(),
    seek: (t) => v.animator.seek(t),
    robots: cfg.robots.map((r) => r.name),
  };
})();
