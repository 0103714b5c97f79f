// forcegrasp viewer: hand, object, force map, keypoints and scores of grasps, in three.js.
//
// One script for both pages: the static page of `forcegrasp view` (its data inlined in the
// #fg-data element) and the service's /viewer (the user uploads a mesh; the page calls
// POST /viewer/object, GET /v1/hand and POST /v1/grasps with return_mesh and return_maps).
// Everything it shows comes in the wire formats of forcegrasp.api: base64 little-endian arrays.
//
// window.fgViewer is the page's handle for tests and scripts: state ("loading", "ready",
// "working", "shown", "error"), message, grasp (index shown), select(i), probe(n).

const HAND_RGB = 0xeeb28c; // skin
const OBJECT_RGB = 0x5b8fd6; // steel blue
const ARROW_RGB = 0xb2182b; // keypoint forces
const GRAVITY_RGB = 0x2a7f2a;
const CONTACT_THRESHOLD = 0.5;
const FORCE_FLOOR_N = 1e-3; // as model/render/scene.py: a generator's trace force is not a contact
// A map point drawn as a contact (as scene.contacts_from_maps): likely enough, or carrying a force.
const isShownContact = (contact, force) => contact >= CONTACT_THRESHOLD || force >= FORCE_FLOOR_N;
// matplotlib's plasma at five stops (the colour bar of `forcegrasp render` too)
const PLASMA = [
  [0.0, [0.050, 0.030, 0.528]],
  [0.25, [0.494, 0.012, 0.658]],
  [0.5, [0.798, 0.280, 0.470]],
  [0.75, [0.973, 0.585, 0.252]],
  [1.0, [0.940, 0.975, 0.131]],
];

const viewer = {
  state: "loading", message: "", grasp: -1, count: 0,
  select: () => {}, probe: () => ({}),
};
window.fgViewer = viewer;

const $ = (id) => document.getElementById(id);

function setState(state, message = "") {
  viewer.state = state;
  viewer.message = message;
  const el = $("fg-status");
  if (el) {
    el.textContent = message;
    el.className = state === "error" ? "error" : "";
  }
}

async function loadThree() {
  // The vendored modules are inlined as text; each becomes a blob: module, and the two relative or
  // bare imports are pointed at those URLs (no network, no import map).
  const text = (id) => $(id).textContent;
  const url = (code) => URL.createObjectURL(new Blob([code], { type: "text/javascript" }));
  const core = url(text("three-core"));
  const mod = url(text("three-module").replaceAll("'./three.core.js'", JSON.stringify(core)));
  const orbit = url(text("three-orbit").replace("from 'three'", "from " + JSON.stringify(mod)));
  const THREE = await import(mod);
  const { OrbitControls } = await import(orbit);
  return { THREE, OrbitControls };
}

// ---------------------------------------------------------------------------------- wire arrays

function bytes(b64) {
  const s = atob(b64);
  const out = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
  return out;
}

function decode(b64, dtype, count) {
  const raw = bytes(b64);
  const Type = { float32: Float32Array, int32: Int32Array, uint8: Uint8Array }[dtype];
  if (!Type) throw new Error("unknown dtype " + dtype);
  const arr = new Type(raw.buffer, raw.byteOffset, raw.byteLength / Type.BYTES_PER_ELEMENT);
  if (count !== undefined && arr.length !== count) {
    throw new Error(`expected ${count} ${dtype} values, got ${arr.length}`);
  }
  return arr;
}

function prod(shape) { return shape.reduce((a, b) => a * b, 1); }

function plasma(t) {
  t = Math.min(1, Math.max(0, t));
  for (let i = 1; i < PLASMA.length; i++) {
    const [t1, c1] = PLASMA[i];
    const [t0, c0] = PLASMA[i - 1];
    if (t <= t1) {
      const u = (t - t0) / (t1 - t0);
      return c0.map((v, k) => v + u * (c1[k] - v));
    }
  }
  return PLASMA[PLASMA.length - 1][1];
}

// -------------------------------------------------------------------------------------- the scene

function makeView(THREE, OrbitControls, canvasHost) {
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  canvasHost.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xffffff);
  const camera = new THREE.PerspectiveCamera(35, 1, 0.001, 100);
  scene.add(camera);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8a8a, 1.6));
  const key = new THREE.DirectionalLight(0xffffff, 1.8);
  key.position.set(-0.4, 0.6, 1.0);
  camera.add(key);
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.enableDamping = false;
  const render = () => renderer.render(scene, camera);
  controls.addEventListener("change", render);
  const resize = () => {
    const w = canvasHost.clientWidth || 800;
    const h = canvasHost.clientHeight || 600;
    renderer.setSize(w, h, false);
    renderer.domElement.style.width = w + "px";
    renderer.domElement.style.height = h + "px";
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    render();
  };
  window.addEventListener("resize", resize);
  resize();
  return { THREE, renderer, scene, camera, controls, render, resize, groups: {} };
}

function clearGroup(view, name) {
  const g = view.groups[name];
  if (!g) return;
  view.scene.remove(g);
  g.traverse((o) => {
    if (o.geometry) o.geometry.dispose();
    if (o.material) o.material.dispose();
  });
  delete view.groups[name];
}

function addGroup(view, name) {
  clearGroup(view, name);
  const g = new view.THREE.Group();
  view.groups[name] = g;
  view.scene.add(g);
  return g;
}

function faceNormalsAndCentroids(pos, idx) {
  const nf = idx.length / 3;
  const cent = new Float32Array(nf * 3);
  const nrm = new Float32Array(nf * 3);
  for (let f = 0; f < nf; f++) {
    const a = idx[3 * f] * 3, b = idx[3 * f + 1] * 3, c = idx[3 * f + 2] * 3;
    const ux = pos[b] - pos[a], uy = pos[b + 1] - pos[a + 1], uz = pos[b + 2] - pos[a + 2];
    const vx = pos[c] - pos[a], vy = pos[c + 1] - pos[a + 1], vz = pos[c + 2] - pos[a + 2];
    let nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    const l = Math.hypot(nx, ny, nz) || 1;
    nrm.set([nx / l, ny / l, nz / l], 3 * f);
    for (let k = 0; k < 3; k++) cent[3 * f + k] = (pos[a + k] + pos[b + k] + pos[c + k]) / 3;
  }
  return { cent, nrm };
}

function nearestNormal(obj, p) {
  let best = Infinity, bi = 0;
  const c = obj.cent;
  for (let f = 0; f < c.length / 3; f++) {
    const d = (c[3 * f] - p[0]) ** 2 + (c[3 * f + 1] - p[1]) ** 2 + (c[3 * f + 2] - p[2]) ** 2;
    if (d < best) { best = d; bi = f; }
  }
  return [obj.nrm[3 * bi], obj.nrm[3 * bi + 1], obj.nrm[3 * bi + 2]];
}

function showObject(view, obj) {
  const { THREE } = view;
  const g = addGroup(view, "object");
  const geo = new THREE.BufferGeometry();
  geo.setAttribute("position", new THREE.BufferAttribute(obj.vertices, 3));
  geo.setIndex(new THREE.BufferAttribute(obj.faces, 1));
  geo.computeVertexNormals();
  geo.computeBoundingBox();
  geo.computeBoundingSphere();
  const mat = new THREE.MeshLambertMaterial({
    color: OBJECT_RGB, flatShading: true, side: THREE.DoubleSide,
    transparent: obj.opacity < 1, opacity: obj.opacity,
  });
  const mesh = new THREE.Mesh(geo, mat);
  mesh.name = "object";
  g.add(mesh);
  view.objectMesh = mesh;
}

function showHand(view, data, i) {
  const { THREE } = view;
  const grasp = data.grasps[i];
  const g = addGroup(view, "hand");
  const geo = new THREE.BufferGeometry();
  geo.setAttribute("position", new THREE.BufferAttribute(grasp.vertices, 3));
  geo.setIndex(new THREE.BufferAttribute(data.hand.faces, 1));
  geo.computeVertexNormals();
  geo.computeBoundingBox();
  geo.computeBoundingSphere();
  let mat;
  if (data.colourParts && data.hand.parts) {
    const col = new Float32Array(grasp.vertices.length);
    const c = new THREE.Color();
    for (let v = 0; v < data.hand.parts.length; v++) {
      c.setHSL((data.hand.parts[v] * 0.618) % 1, 0.45, 0.68);
      col.set([c.r, c.g, c.b], 3 * v);
    }
    geo.setAttribute("color", new THREE.BufferAttribute(col, 3));
    mat = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide });
  } else {
    mat = new THREE.MeshLambertMaterial({ color: HAND_RGB, side: THREE.DoubleSide });
  }
  const mesh = new THREE.Mesh(geo, mat);
  mesh.name = "hand";
  g.add(mesh);
  view.handMesh = mesh;
}

function makeArrow(THREE, origin, dir, length, colour, radius) {
  // a shaded arrow (cylinder and cone: WebGL lines are one pixel wide), from origin along dir
  const g = new THREE.Group();
  const mat = new THREE.MeshLambertMaterial({ color: colour, emissive: colour, emissiveIntensity: 0.35 });
  const head = Math.min(length * 0.35, radius * 5);
  const shaft = new THREE.Mesh(new THREE.CylinderGeometry(radius, radius, length - head, 12), mat);
  shaft.position.y = (length - head) / 2;
  const cone = new THREE.Mesh(new THREE.ConeGeometry(radius * 2.4, head, 16), mat);
  cone.position.y = length - head / 2;
  g.add(shaft, cone);
  g.position.copy(origin);
  g.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), dir.clone().normalize());
  return g;
}

let DOT = null;
function dotTexture(THREE) {
  // a round point sprite with a dark rim (points are squares without one)
  if (DOT) return DOT;
  const c = document.createElement("canvas");
  c.width = c.height = 32;
  const g = c.getContext("2d");
  g.beginPath();
  g.arc(16, 16, 14, 0, 2 * Math.PI);
  g.fillStyle = "#ffffff";
  g.fill();
  g.lineWidth = 3;
  g.strokeStyle = "#202020";
  g.stroke();
  DOT = new THREE.CanvasTexture(c);
  DOT.colorSpace = THREE.SRGBColorSpace;
  return DOT;
}

function onTop(obj, order) {
  obj.renderOrder = order;
  obj.traverse((o) => {
    if (o.material) { o.material.depthTest = false; o.material.depthWrite = false; }
    o.renderOrder = order;
  });
}

function showForces(view, data, i, size) {
  const { THREE } = view;
  const grasp = data.grasps[i];
  const g = addGroup(view, "forces");
  const maps = grasp.maps;
  if (maps && maps.points && maps.points.length) {
    const keep = [];
    for (let k = 0; k < maps.points.length; k++) {
      if (isShownContact(maps.contact[k], maps.force[k])) keep.push(k);
    }
    keep.sort((a, b) => maps.force[a] - maps.force[b]); // strongest drawn last, on top
    const pos = new Float32Array(keep.length * 3);
    const col = new Float32Array(keep.length * 3);
    const fmax = grasp.contactMax || 1;
    const c = new THREE.Color();
    keep.forEach((k, j) => {
      pos.set(maps.points[k], 3 * j);
      c.setRGB(...plasma(maps.force[k] / fmax), THREE.SRGBColorSpace); // stored linear
      col.set([c.r, c.g, c.b], 3 * j);
    });
    const geo = new THREE.BufferGeometry();
    geo.setAttribute("position", new THREE.BufferAttribute(pos, 3));
    geo.setAttribute("color", new THREE.BufferAttribute(col, 3));
    const pts = new THREE.Points(geo, new THREE.PointsMaterial({
      size: 9, sizeAttenuation: false, vertexColors: true, map: dotTexture(THREE), alphaTest: 0.5,
    }));
    pts.name = "contacts";
    onTop(pts, 10);
    g.add(pts);
  }
  const kp = grasp.keypoints;
  if (kp && kp.points && kp.points.length) {
    const kmax = grasp.keypointMax || 1;
    kp.points.forEach((p, k) => {
      const f = kp.forces ? kp.forces[k] : 0;
      const ball = new THREE.Mesh(
        new THREE.SphereGeometry(size * 0.012, 16, 12),
        new THREE.MeshBasicMaterial({ color: 0xffffff }),
      );
      ball.position.set(p[0], p[1], p[2]);
      onTop(ball, 12);
      g.add(ball);
      if (f > 0) {
        const n = nearestNormal(data.object, p);
        const len = (f / kmax) * size * 0.25;
        const origin = new THREE.Vector3(p[0] + n[0] * len, p[1] + n[1] * len, p[2] + n[2] * len);
        const dir = new THREE.Vector3(-n[0], -n[1], -n[2]);
        const arrow = makeArrow(THREE, origin, dir, len, ARROW_RGB, size * 0.004);
        onTop(arrow, 11);
        g.add(arrow);
      }
    });
  }
}

function showGravity(view, data, box, size) {
  const { THREE } = view;
  const g = addGroup(view, "gravity");
  const gv = new THREE.Vector3(...data.gravity).normalize();
  // beside the object, on the side the camera first looks from, pointing down
  const obox = view.objectMesh.geometry.boundingBox;
  const centre = obox.getCenter(new THREE.Vector3());
  const side = new THREE.Vector3().crossVectors(gv, view.frontDir).normalize();
  const half = obox.getSize(new THREE.Vector3()).length() / 2;
  const length = size * 0.22;
  const start = centre.clone().addScaledVector(side, half + size * 0.08).addScaledVector(gv, -length / 2);
  const arrow = makeArrow(THREE, start, gv, length, GRAVITY_RGB, size * 0.005);
  arrow.name = "gravity";
  g.add(arrow);
}

function frameCamera(view, data, box) {
  const { THREE, camera, controls } = view;
  const up = new THREE.Vector3(...data.gravity).normalize().negate();
  const centre = box.getCenter(new THREE.Vector3());
  // the vertex means, as `forcegrasp render` takes them (its pictures and this view agree)
  const mean = (mesh) => {
    const a = mesh.geometry.attributes.position.array;
    const m = new THREE.Vector3();
    for (let k = 0; k < a.length; k += 3) m.x += a[k], m.y += a[k + 1], m.z += a[k + 2];
    return m.multiplyScalar(3 / a.length);
  };
  const objCentre = mean(view.objectMesh);
  const handCentre = mean(view.handMesh);
  // from the hand's side (as `forcegrasp render`'s first view): azimuth -25 deg, elevation 20 deg
  let front = handCentre.clone().sub(objCentre);
  front.addScaledVector(up, -front.dot(up));
  if (front.length() < 1e-9) {
    front = new THREE.Vector3(1, 0, 0);
    front.addScaledVector(up, -front.dot(up));
    if (front.length() < 1e-9) front = new THREE.Vector3(0, 1, 0);
  }
  front.normalize();
  const sideDir = new THREE.Vector3().crossVectors(up, front);
  const az = (-25 * Math.PI) / 180, el = (20 * Math.PI) / 180;
  const toCam = front.clone().multiplyScalar(Math.cos(el) * Math.cos(az))
    .addScaledVector(sideDir, Math.cos(el) * Math.sin(az)).addScaledVector(up, Math.sin(el));
  const radius = box.getSize(new THREE.Vector3()).length() / 2;
  const dist = (radius / Math.sin((camera.fov * Math.PI) / 360)) * 1.05;
  camera.up.copy(up);
  camera.position.copy(centre).addScaledVector(toCam, dist);
  camera.near = dist / 100;
  camera.far = dist * 10;
  camera.updateProjectionMatrix();
  controls.target.copy(centre);
  controls.update();
  view.frontDir = front;
}

// --------------------------------------------------------------------------------------- the page

function fmt(x, digits = 2) {
  return typeof x === "number" && isFinite(x) ? x.toFixed(digits) : "n/a";
}

function graspLabel(g, i) {
  const st = g.stability;
  let s = `#${i}`;
  if (st && st.displacement_cm != null) s += ` · ${fmt(st.displacement_cm, 1)} cm`;
  if (st) s += st.stable ? " ✓" : " ✗";
  return s;
}

function showDetails(data, i) {
  const g = data.grasps[i];
  const rows = [["method", data.method], ["hand", data.hand.model]];
  const st = g.stability;
  if (st) {
    rows.push(["displacement", fmt(st.displacement_cm, 2) + " cm"]);
    rows.push(["stable (< 2 cm)", st.stable ? "yes" : "no"]);
    if (st.six_direction_success != null) rows.push(["six directions", st.six_direction_success ? "held" : "failed"]);
    if (st.penetration_depth_mm != null) rows.push(["penetration", fmt(st.penetration_depth_mm, 1) + " mm"]);
    if (st.penetration_volume_cm3 != null) rows.push(["penetration vol.", fmt(st.penetration_volume_cm3, 2) + " cm³"]);
    if (st.in_contact != null) rows.push(["in contact", st.in_contact ? "yes" : "no"]);
  } else {
    rows.push(["scores", "not run (tick 'score')"]);
  }
  if (g.keypoints && g.keypoints.forces) {
    rows.push(["keypoint forces", g.keypoints.forces.map((f) => fmt(f, 1)).join(", ") + " N"]);
  }
  for (const [k, v] of Object.entries(g.energies || {})) rows.push([k, fmt(v, 3)]);
  const t = $("fg-details");
  t.innerHTML = "";
  for (const [k, v] of rows) {
    const tr = document.createElement("tr");
    const a = document.createElement("th"); a.textContent = k;
    const b = document.createElement("td"); b.textContent = String(v);
    tr.append(a, b);
    t.appendChild(tr);
  }
}

function showLegend(grasp) {
  // the colour bar and arrows are scaled per grasp (each its own largest force)
  const el = $("fg-legend");
  const hasMaps = grasp.maps && grasp.maps.points && grasp.maps.points.length;
  const hasKp = grasp.keypoints && grasp.keypoints.points && grasp.keypoints.points.length;
  el.innerHTML = "";
  if (hasMaps) {
    const stops = PLASMA.map(([t, c]) => `rgb(${c.map((v) => Math.round(v * 255)).join(",")}) ${t * 100}%`);
    el.insertAdjacentHTML("beforeend",
      `<div>contact points: normal force</div><div class="bar" style="background:linear-gradient(to right,${stops.join(",")})"></div>` +
      `<div class="ticks"><span>0</span><span>${fmt(grasp.contactMax, 2)} N</span></div>`);
  } else {
    el.insertAdjacentHTML("beforeend", "<div>no force map in this grasp</div>");
  }
  if (hasKp) {
    el.insertAdjacentHTML("beforeend",
      `<div><span class="swatch" style="background:#fff;border:1px solid #000"></span> keypoints, ` +
      `<span class="swatch" style="background:#b2182b"></span> their forces (longest ${fmt(grasp.keypointMax, 1)} N)</div>`);
  }
  el.insertAdjacentHTML("beforeend",
    `<div><span class="swatch" style="background:#eeb28c"></span> hand ` +
    `<span class="swatch" style="background:#5b8fd6"></span> object ` +
    `<span class="swatch" style="background:#2a7f2a"></span> gravity</div>`);
}

function prepare(hand, response, object) {
  // The wire answers -> typed arrays; checks that the hand fits the grasps.
  const V = hand.num_vertices;
  const h = {
    model: hand.model,
    faces: new Uint32Array(decode(hand.faces, hand.faces_dtype || "int32", prod(hand.faces_shape))),
    parts: hand.parts ? decode(hand.parts, hand.parts_dtype || "uint8", V) : null,
  };
  const o = {
    name: object.name,
    vertices: decode(object.vertices, "float32", prod(object.shape)),
    faces: new Uint32Array(decode(object.faces, "int32", prod(object.faces_shape))),
    opacity: 1.0,
  };
  Object.assign(o, faceNormalsAndCentroids(o.vertices, o.faces));
  const grasps = response.grasps.map((g, i) => {
    if (!g.mesh) throw new Error(`grasp ${i} has no mesh (ask with return_mesh=true)`);
    if (g.hand && g.hand.model !== hand.model) {
      throw new Error(`grasp ${i} is for hand ${g.hand.model}, the hand served is ${hand.model}`);
    }
    return { ...g, vertices: decode(g.mesh.vertices, g.mesh.dtype || "float32", V * 3) };
  });
  for (const g of grasps) {
    g.contactMax = 0;
    g.keypointMax = 0;
    if (g.maps && g.maps.force) {
      g.maps.force.forEach((f, k) => {
        if (isShownContact(g.maps.contact[k], f)) g.contactMax = Math.max(g.contactMax, f);
      });
    }
    if (g.keypoints && g.keypoints.forces) g.keypointMax = Math.max(0, ...g.keypoints.forces);
  }
  return {
    hand: h, object: o, grasps, gravity: response.gravity, method: response.method,
    colourParts: false,
  };
}

function present(view, data) {
  showObject(view, data.object);
  const list = $("fg-grasps");
  list.innerHTML = "";
  data.grasps.forEach((g, i) => {
    const b = document.createElement("button");
    b.textContent = graspLabel(g, i);
    b.dataset.index = String(i);
    b.addEventListener("click", () => select(i));
    list.appendChild(b);
  });
  const select = (i) => {
    i = ((i % data.grasps.length) + data.grasps.length) % data.grasps.length;
    showHand(view, data, i);
    const box = new view.THREE.Box3()
      .setFromObject(view.objectMesh).union(new view.THREE.Box3().setFromObject(view.handMesh));
    const size = box.getSize(new view.THREE.Vector3()).length();
    if (viewer.grasp < 0) frameCamera(view, data, box);
    showForces(view, data, i, size);
    showGravity(view, data, box, size);
    for (const b of list.children) b.classList.toggle("active", Number(b.dataset.index) === i);
    showDetails(data, i);
    showLegend(data.grasps[i]);
    viewer.grasp = i;
    view.render();
  };
  viewer.select = select;
  viewer.count = data.grasps.length;
  viewer.grasp = -1;
  select(0);
  $("fg-opacity").oninput = (e) => {
    const m = view.objectMesh.material;
    m.opacity = Number(e.target.value);
    m.transparent = m.opacity < 1;
    m.needsUpdate = true;
    view.render();
  };
  $("fg-parts").onchange = (e) => {
    data.colourParts = e.target.checked;
    select(viewer.grasp);
  };
  $("fg-reset").onclick = () => {
    const box = new view.THREE.Box3()
      .setFromObject(view.objectMesh).union(new view.THREE.Box3().setFromObject(view.handMesh));
    frameCamera(view, data, box);
    view.render();
  };
  viewer.probe = (n = 12) => probe(view, n);
  setState("shown", `${data.grasps.length} grasp(s) by ${data.method} on ${data.object.name}`);
}

function probe(view, n) {
  // Screen points where a ray from the camera first meets the hand or the object (CPU raycast on
  // the geometry): what the GPU should have drawn there. CSS pixels of the page.
  const { THREE, camera, renderer } = view;
  const rect = renderer.domElement.getBoundingClientRect();
  const ray = new THREE.Raycaster();
  const out = { hand: [], object: [], rect: [rect.left, rect.top, rect.width, rect.height] };
  const first = (x, y) => {
    ray.setFromCamera(new THREE.Vector2(x, y), camera);
    const hits = ray.intersectObjects([view.handMesh, view.objectMesh], false);
    return hits.length ? hits[0].object.name : null;
  };
  const steps = 28;
  const dx = 6 / rect.width, dy = 6 / rect.height; // 3 CSS pixels in normalised coordinates
  for (let iy = 1; iy < steps; iy++) {
    for (let ix = 1; ix < steps; ix++) {
      const x = (ix / steps) * 2 - 1, y = (iy / steps) * 2 - 1;
      const name = first(x, y);
      if (!name) continue;
      // keep points inside a surface: the four neighbours 3 px away meet the same surface
      if ([[dx, 0], [-dx, 0], [0, dy], [0, -dy]].some(([a, b]) => first(x + a, y + b) !== name)) continue;
      const px = rect.left + ((x + 1) / 2) * rect.width;
      const py = rect.top + ((1 - y) / 2) * rect.height;
      out[name].push([px, py]);
    }
  }
  const pick = (a) => {
    if (a.length <= n) return a;
    const step = a.length / n;
    return Array.from({ length: n }, (_, k) => a[Math.floor(k * step)]);
  };
  return { hand: pick(out.hand), object: pick(out.object), rect: out.rect };
}

// -------------------------------------------------------------------------------------- service

async function api(path, init = {}) {
  const key = $("fg-key") ? $("fg-key").value.trim() : "";
  const headers = new Headers(init.headers || {});
  if (key) headers.set("X-API-Key", key);
  const r = await fetch(path, { ...init, headers });
  let body = null;
  try { body = await r.json(); } catch (e) { body = null; }
  if (!r.ok) {
    const msg = body && body.message ? `${body.code}: ${body.message}` : `HTTP ${r.status}`;
    throw new Error(`${path}: ${msg}`);
  }
  return { status: r.status, body };
}

function readParams() {
  const gravity = ["fg-gx", "fg-gy", "fg-gz"].map((id) => Number($(id).value));
  return {
    n: Number($("fg-n").value),
    gravity,
    method: $("fg-method").value,
    seed: Number($("fg-seed").value),
    units: $("fg-units").value,
    score: $("fg-score").checked,
  };
}

async function waitJob(url, onProgress) {
  for (let i = 0; i < 3600; i++) {
    const { body } = await api(url);
    if (body.status === "succeeded") return body.result;
    if (body.status === "failed" || body.status === "cancelled") {
      throw new Error(`job ${body.status}: ${body.error ? body.error.message : ""}`);
    }
    onProgress(body.progress || 0);
    await new Promise((r) => setTimeout(r, 1000));
  }
  throw new Error("the job did not finish");
}

async function generate(view) {
  const file = $("fg-file").files[0];
  if (!file) { setState("error", "choose a mesh file first"); return; }
  const p = readParams();
  setState("working", `generating ${p.n} grasp(s) by ${p.method}...`);
  $("fg-go").disabled = true;
  try {
    const form = (params) => {
      const f = new FormData();
      f.append("mesh", file, file.name);
      f.append("params", JSON.stringify(params));
      return f;
    };
    const [hand, object, answer] = await Promise.all([
      viewer.hand ? Promise.resolve({ body: viewer.hand }) : api("/v1/hand"),
      api("/viewer/object", { method: "POST", body: form({ units: p.units, gravity: p.gravity }) }),
      api("/v1/grasps", {
        method: "POST",
        body: form({ ...p, return_mesh: true, return_maps: true }),
      }),
    ]);
    viewer.hand = hand.body;
    let response = answer.body;
    if (answer.status === 202) {
      response = await waitJob(response.url, (f) => setState("working", `queued job: ${Math.round(f * 100)} %`));
    }
    present(view, prepare(viewer.hand, response, object.body));
  } catch (e) {
    setState("error", String(e.message || e));
  } finally {
    $("fg-go").disabled = false;
  }
}

async function fillMethods() {
  try {
    const key = $("fg-key").value.trim();
    const r = await fetch("/v1/ready", { headers: key ? { "X-API-Key": key } : {} });
    if (r.status === 401 || r.status === 403) {
      setState("ready", "this service needs an API key: type it below");
      return;
    }
    const body = await r.json();
    const methods = body.methods || (body.details && body.details[0] && body.details[0].methods) || {};
    const sel = $("fg-method");
    const names = Object.keys(methods);
    if (!names.length) return;
    sel.innerHTML = "";
    for (const m of names) {
      const o = document.createElement("option");
      o.value = m;
      o.textContent = methods[m] === "loaded" ? m : `${m} (${methods[m]})`;
      o.disabled = methods[m] !== "loaded";
      if (m === body.default_method) o.selected = true;
      sel.appendChild(o);
    }
  } catch (e) { /* keep the defaults */ }
}

// ----------------------------------------------------------------------------------------- start

async function main() {
  try {
    const { THREE, OrbitControls } = await loadThree();
    const view = makeView(THREE, OrbitControls, $("fg-canvas"));
    viewer.view = view;
    window.addEventListener("keydown", (e) => {
      if (viewer.count && (e.key === "ArrowRight" || e.key === "ArrowLeft") && e.target.tagName !== "INPUT") {
        viewer.select(viewer.grasp + (e.key === "ArrowRight" ? 1 : -1));
      }
    });
    const embedded = $("fg-data");
    if (embedded && embedded.textContent.trim()) {
      const d = JSON.parse(embedded.textContent);
      document.body.classList.add("static");
      present(view, prepare(d.hand, d.response, d.object));
    } else {
      $("fg-go").addEventListener("click", () => generate(view));
      setState("ready", "upload a mesh and press Generate");
      $("fg-key").addEventListener("change", fillMethods);
      fillMethods();
    }
  } catch (e) {
    setState("error", String(e.message || e));
    console.error(e);
  }
}

main();
