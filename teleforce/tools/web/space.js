// The paper's virtual space (Fig. 7) in 3-D: the machine posed from its measured strokes, its
// surroundings, the object between the forks coloured by the classifier and squeezed as the
// simulated machine reports. No kinematics here: the server sends the machine's dimensions once
// (/scene) and, with every snapshot, the angles its strokes give (teleforce.tools.scene.pose).
// Frame: the boom's foot pin at the origin, x forward, y to the left, z up.
import * as THREE from "three";
import { OrbitControls } from "three/addons/OrbitControls.js";

const CLASS_COLOURS = { soft: 0xff8fc7, hard: 0xd62828, undetermined: 0xbdbdbd };
const OBJECT_COLOURS = { concrete: 0x9e9e9e, tyre: 0x303030, foam: 0xf5d76e };
const YELLOW = 0xf2b705;

function box(size, colour, opts = {}) {
  const mesh = new THREE.Mesh(new THREE.BoxGeometry(...size),
    new THREE.MeshLambertMaterial({ color: colour, ...opts }));
  return mesh;
}

function pivot(parent, x, y, z) {
  const g = new THREE.Group();
  g.position.set(x, y, z);
  parent.add(g);
  return g;
}

// A fork: a long plate with two tines, hinged at its group's origin, along +x.
function fork(length, colour, opts) {
  const g = new THREE.Group();
  for (const side of [-0.09, 0.09]) {
    const tine = box([length, 0.05, 0.035], colour, opts);
    tine.position.set(length / 2, side, 0);
    g.add(tine);
  }
  const hub = box([0.08, 0.24, 0.05], colour, opts);
  hub.position.set(0.04, 0, 0);
  g.add(hub);
  return g;
}

function softwareGL() {
  const gl = document.createElement("canvas").getContext("webgl");
  const info = gl && gl.getExtension("WEBGL_debug_renderer_info");
  const name = info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : "";
  return /swiftshader|llvmpipe|software/i.test(name);
}

export function buildSpace(container, geo) {
  THREE.Object3D.DEFAULT_UP.set(0, 0, 1);
  // Without a GPU (software WebGL: a headless browser, a remote desktop) each frame is drawn by
  // the CPU and copied back to the page: there the view is drawn at most 4 times a second and
  // without antialiasing (headless Chromium here: the page took 41 % of a core, 28 % without it).
  const soft = softwareGL();
  const renderer = new THREE.WebGLRenderer({ antialias: !soft });
  const width = container.clientWidth || 640, height = container.clientHeight || 420;
  renderer.setSize(width, height);
  renderer.setPixelRatio(soft ? 1 : window.devicePixelRatio || 1);
  container.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xdfe9f3);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8d7b5a, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 1.8);
  sun.position.set(3, 4, 6);
  scene.add(sun);

  const groundZ = geo.ground_z_m, axisX = -geo.swing_axis_behind_pin_m;
  const ground = new THREE.Mesh(new THREE.CircleGeometry(8, 64), new THREE.MeshLambertMaterial({ color: 0xc8b99a }));
  ground.position.set(axisX, 0, groundZ);
  scene.add(ground);
  // The wall the swing meets (at the swing angle of its stroke), standing beyond the boom's side.
  const wall = box([2.2, 0.2, 1.4], 0xa1887f);
  const wallAt = geo.wall_rad + 0.2 / geo.wall_radius_m;
  wall.position.set(axisX + geo.wall_radius_m * Math.cos(wallAt), geo.wall_radius_m * Math.sin(wallAt), groundZ + 0.7);
  wall.rotation.z = wallAt;
  scene.add(wall);

  const [trackL, trackW, trackH] = geo.track_m, [bodyL, bodyW, bodyH] = geo.body_m;
  const tracks = box([trackL, trackW, trackH], 0x37474f);
  tracks.position.set(axisX, 0, groundZ + trackH / 2);
  scene.add(tracks);

  const upper = pivot(scene, axisX, 0, 0);  // turns with the swing, about the vertical axis
  const bodyTop = groundZ + trackH + bodyH;
  const body = box([bodyL, bodyW, bodyH], YELLOW);
  body.position.set(geo.swing_axis_behind_pin_m - bodyL / 2, 0, groundZ + trackH + bodyH / 2);
  upper.add(body);
  const cab = box([0.7, 0.4, 0.9], 0x90a4ae, { transparent: true, opacity: 0.35 });
  cab.position.set(-0.25, 0.28, bodyTop + 0.45);
  upper.add(cab);
  const bracket = box([0.2, 0.2, -bodyTop + 0.1], YELLOW);
  bracket.position.set(geo.swing_axis_behind_pin_m - 0.1, 0, bodyTop / 2 + 0.05);
  upper.add(bracket);

  const boom = pivot(upper, geo.swing_axis_behind_pin_m, 0, 0);  // the foot pin
  const boomMesh = box([geo.boom_m, 0.18, 0.22], YELLOW);
  boomMesh.position.x = geo.boom_m / 2;
  boom.add(boomMesh);
  const arm = pivot(boom, geo.boom_m, 0, 0);  // the elbow
  const armMesh = box([geo.arm_m, 0.14, 0.16], YELLOW);
  armMesh.position.x = geo.arm_m / 2;
  arm.add(armMesh);
  const glove = pivot(arm, geo.arm_m, 0, 0);  // the forks' pivot; the glove continues the arm
  const L = geo.fork_length_m;
  const front = fork(L, 0x555555), back = fork(L, 0x555555);
  glove.add(front, back);
  const ghost = { transparent: true, opacity: 0.35 };
  const modelFront = fork(L, 0x1565c0, ghost), modelBack = fork(L, 0x1565c0, ghost);
  glove.add(modelFront, modelBack);

  const objects = {};
  for (const [name, o] of Object.entries(geo.objects)) {
    let mesh;
    if (o.round) {  // the tyre: its axle across the machine (y), its tread between the forks
      mesh = new THREE.Mesh(new THREE.TorusGeometry(o.width_m * 0.36, o.width_m * 0.14, 16, 40),
        new THREE.MeshLambertMaterial({ color: OBJECT_COLOURS[name]}));
      mesh.rotation.x = Math.PI / 2;
    } else {  // a block: its "across" dimension between the forks (the glove's z), the others along x and y
      const others = o.size_m.filter((_, i) => i !== o.across);
      mesh = box([others[0], others[1], o.width_m], OBJECT_COLOURS[name]);
    }
    const holder = new THREE.Group();  // scaled across the forks by the squeeze
    holder.add(mesh);
    holder.visible = false;
    holder.userData = { name, width_m: o.width_m, mesh };
    glove.add(holder);
    objects[name] = holder;
  }

  const camera = new THREE.PerspectiveCamera(50, width / height, 0.05, 100);
  camera.position.set(1.5, -1.25, -0.75);  // close beside the glove, a little above it
  const orbit = new OrbitControls(camera, renderer.domElement);
  orbit.target.set(2.3, 0, -1.45);
  orbit.update();
  const cabCamera = new THREE.PerspectiveCamera(70, width / height, 0.05, 100);
  cabCamera.position.set(-0.1, 0.42, bodyTop + 0.75);  // the operator's eyes, in the cab left of the boom
  cabCamera.lookAt(geo.swing_axis_behind_pin_m + 2.2, 0, -1.2);  // the glove's usual work (upper's own frame)
  upper.add(cabCamera);

  // Drawn on demand (a new snapshot, the camera moved), not every frame: software WebGL at 60 Hz
  // would take the page's main thread from the sticks' input.
  let view = "orbit", pose = null, shown = null, due = true, drawnAt = -Infinity;
  const minFrameMs = soft ? 250 : 0;
  orbit.addEventListener("change", () => { due = true; });
  const space = {
    get view() { return view; },
    setView(v) { view = v; orbit.enabled = v === "orbit"; due = true; },
    // One snapshot: pose the meshes from the server's angles, show the object the machine holds.
    update(snap) {
      pose = snap.pose;
      if (!pose) return;
      due = true;
      upper.rotation.z = pose.swing_rad;
      boom.rotation.y = -pose.boom_rad;  // a turn about −y lifts +x towards +z
      arm.rotation.y = -(pose.arm_rad - pose.boom_rad);
      front.rotation.y = -pose.forks_rad / 2;
      back.rotation.y = pose.forks_rad / 2;
      const model = snap.pose.model_forks_rad;
      modelFront.visible = modelBack.visible = model !== undefined && model !== null;
      if (modelFront.visible) { modelFront.rotation.y = -model / 2; modelBack.rotation.y = model / 2; }
      const world = snap.world, r = snap.reaction;
      const name = world ? world.object : "";
      shown = objects[name] || null;
      for (const holder of Object.values(objects)) holder.visible = holder === shown;
      if (shown) {
        const w = shown.userData.width_m, squeezed = Math.min(w * 0.95, world.compression_m);
        shown.position.set(L * Math.cos(pose.forks_rad / 2), 0, 0);  // midway between the tips
        shown.scale.set(1, 1, (w - squeezed) / w);
        const cls = r ? r.object_class : "none";
        shown.userData.mesh.material.color.setHex(CLASS_COLOURS[cls] ?? OBJECT_COLOURS[name]);
        shown.userData.object_class = cls;
        shown.userData.compression_m = squeezed;
      }
    },
    render() {
      const t0 = performance.now();
      if (!due || t0 - drawnAt < minFrameMs) return;
      drawnAt = t0;
      renderer.render(scene, view === "cab" ? cabCamera : camera);
      space.renderMs = performance.now() - t0;
      due = false;
    },
    renderMs: 0,
    software: soft,
    // What the meshes show now, read back from them (the tests compare it with the kinematics).
    read() {
      const at = new THREE.Vector3();
      glove.getWorldPosition(at);
      const obj = shown ? {
        name: shown.userData.name, colour: "#" + shown.userData.mesh.material.color.getHexString(),
        object_class: shown.userData.object_class,
        drawn_width_m: shown.userData.width_m * shown.scale.z, compression_m: shown.userData.compression_m,
      } : null;
      return {
        y_s_m: pose ? pose.y_s_m : null, swing_rad: upper.rotation.z, boom_rad: -boom.rotation.y,
        arm_rad: -boom.rotation.y - arm.rotation.y, forks_rad: back.rotation.y - front.rotation.y,
        glove_world_m: [at.x, at.y, at.z], model_fork: modelFront.visible, object: obj, view,
      };
    },
  };
  return space;
}
