// The parts of three.js trunkbot's page uses, as one classic script (window.THREE).
export {
  AmbientLight, BoxGeometry, BufferAttribute, BufferGeometry, CanvasTexture, CapsuleGeometry,
  CatmullRomCurve3, Color, DirectionalLight, DoubleSide, Group, HemisphereLight, Line,
  LineBasicMaterial, Mesh, MeshLambertMaterial, MeshStandardMaterial, PerspectiveCamera,
  PlaneGeometry, Quaternion, Scene, SphereGeometry, Sprite, SpriteMaterial, Vector3,
  WebGLRenderer, GridHelper, AxesHelper, SRGBColorSpace, EdgesGeometry, LineSegments,
  CylinderGeometry, Matrix4
} from 'three';
export { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
