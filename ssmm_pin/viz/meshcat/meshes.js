// The light meshes of an ssmm_pin page (ssmm_pin/viz/meshcat/meshes.py): each mesh is in
// `window.SSMM_MESHES` once (key -> parts: base64 float32 positions, uint16/uint32 indices,
// Collada material); a robot's link is a placeholder group whose userData.ssmm_mesh names its
// mesh. When meshcat sets a placeholder in the scene, it gets one three.js Mesh per part, all
// robots sharing the parts' geometry. Runs after meshcat's main.min.js, before its viewer exists.
(function () {
  "use strict";
  const THREE = MeshCat.THREE;
  const table = window.SSMM_MESHES || {};
  const geometries = {}; // key -> [BufferGeometry per part], built once

  function bytes(b64) {
    const s = atob(b64);
    const out = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
    return out.buffer;
  }
  function parts(key) {
    if (!geometries[key]) {
      geometries[key] = table[key].map((p) => {
        const g = new THREE.BufferGeometry();
        g.setAttribute("position", new THREE.BufferAttribute(new Float32Array(bytes(p.position)), 3));
        g.setIndex(new THREE.BufferAttribute(p.index16 ? new Uint16Array(bytes(p.index)) : new Uint32Array(bytes(p.index)), 1));
        g.computeVertexNormals();
        g.computeBoundingSphere();
        return g;
      });
    }
    return geometries[key];
  }
  // A Collada material as three.js' ColladaLoader builds it.
  function fileMaterial(m) {
    const M = m.type === "phong" ? THREE.MeshPhongMaterial : m.type === "lambert" ? THREE.MeshLambertMaterial : THREE.MeshBasicMaterial;
    const mat = new M();
    if (m.color) mat.color.fromArray(m.color);
    if (m.specular && mat.specular) mat.specular.fromArray(m.specular);
    if (m.emissive && mat.emissive) mat.emissive.fromArray(m.emissive);
    if (m.shininess && mat.shininess) mat.shininess = m.shininess;
    mat.opacity = m.opacity;
    if (m.opacity < 1) mat.transparent = true;
    if (m.double_sided) mat.side = THREE.DoubleSide;
    return mat;
  }
  // pinocchio's material for a URDF colour: meshcat's MeshPhongMaterial (double-sided).
  function urdfMaterial(m) {
    const mat = new THREE.MeshPhongMaterial({ color: m.color, side: THREE.DoubleSide });
    if (m.opacity < 1) {
      mat.transparent = true;
      mat.opacity = m.opacity;
    }
    return mat;
  }
  function fill(group) {
    const key = group.userData.ssmm_mesh;
    if (!table[key]) {
      console.error("ssmm_pin: mesh " + key + " is not in the page");
      return;
    }
    const override = group.userData.ssmm_material;
    const shared = override ? urdfMaterial(override) : null;
    parts(key).forEach((g, i) => {
      const mesh = new THREE.Mesh(g, shared || fileMaterial(table[key][i].material));
      mesh.castShadow = true;
      mesh.receiveShadow = true;
      group.add(mesh);
    });
  }
  const setObject = MeshCat.Viewer.prototype.set_object;
  MeshCat.Viewer.prototype.set_object = function (path, object) {
    if (object && object.userData && object.userData.ssmm_mesh !== undefined && object.children.length === 0) fill(object);
    return setObject.call(this, path, object);
  };
})();
