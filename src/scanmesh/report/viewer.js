// scanmesh viewer (the report's index.html, scanmesh view): one WebGL canvas showing one
// mesh or point cloud at a time. Drag to orbit, wheel to zoom, double-click to reset.
// Lambert shading under a headlight, lit the same from both sides, like scanmesh.render;
// points without normals are shaded by depth instead. Works from file://: each mesh is a
// script (mesh/NAME.js, or inline) that calls scanmeshViewer.receive(key, data), with
// data.kind ("mesh" or "points"), data.positions (base64 little-endian float32 x,y,z),
// data.indices (base64 uint32, meshes), and optionally data.colors (base64 uint8 r,g,b per
// vertex) and data.normals (base64 int8 x,y,z per point, clouds).
// A canvas with a data-fill attribute is sized to its box on the page (times the pixel ratio).
(function () {
  "use strict";

  var BACKGROUND = [30 / 255, 34 / 255, 40 / 255]; // #1e2228, the page's tests look for it
  var COLOR = [176 / 255, 196 / 255, 222 / 255];
  var AMBIENT = 0.22;
  var FOV = Math.PI / 6;

  // Attributes without a buffer (a mesh's colours, a cloud's normals when it has none) take
  // a constant value instead: the default colour, and a zero normal (shaded by depth).
  var VERTEX_SHADER = [
    "attribute vec3 position;",
    "attribute vec3 normal;",
    "attribute vec3 color;",
    "uniform mat4 projection;",
    "uniform mat4 modelview;",
    "uniform mat3 rotation;",
    "uniform float pointSize;",
    "varying vec3 eyeNormal;",
    "varying vec3 vertexColor;",
    "varying float eyeDepth;",
    "void main() {",
    "  eyeNormal = rotation * normal;",
    "  vertexColor = color;",
    "  vec4 eye = modelview * vec4(position, 1.0);",
    "  eyeDepth = -eye.z;",
    "  gl_PointSize = pointSize;",
    "  gl_Position = projection * eye;",
    "}"
  ].join("\n");

  var FRAGMENT_SHADER = [
    "precision mediump float;",
    "uniform vec3 light;",
    "uniform float ambient;",
    "uniform float roundPoints;",
    "uniform vec2 depthRange;",
    "varying vec3 eyeNormal;",
    "varying vec3 vertexColor;",
    "varying float eyeDepth;",
    "void main() {",
    "  if (roundPoints > 0.5 && length(gl_PointCoord - vec2(0.5)) > 0.5) discard;",
    "  float len = length(eyeNormal);",
    "  float depth = clamp((eyeDepth - depthRange.x) / depthRange.y, 0.0, 1.0);",
    "  float lambert = len > 0.0 ? abs(dot(eyeNormal / len, light)) : 1.0 - 0.4 * depth;",
    "  gl_FragColor = vec4(vertexColor * (ambient + (1.0 - ambient) * lambert), 1.0);",
    "}"
  ].join("\n");

  var gl = null, program = null, canvas = null, status = null;
  var meshes = {};        // key -> decoded data, once its script has run
  var requested = {};     // key -> true once its script tag is in the page
  var current = null;     // {key, points, count, indexType, radius, buffers}
  var view = {azimuth: 0, elevation: 0, zoom: 1, initial: [0, 0]};
  var wanted = null;

  function decode(text, Type) {
    var binary = atob(text);
    var bytes = new Uint8Array(binary.length);
    for (var i = 0; i < binary.length; i++) bytes[i] = binary.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  // Area-weighted vertex normals (the cross product of two edges, summed per corner).
  function vertexNormals(p, f) {
    var n = new Float32Array(p.length);
    for (var t = 0; t < f.length; t += 3) {
      var a = 3 * f[t], b = 3 * f[t + 1], c = 3 * f[t + 2];
      var ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
      var vx = p[c] - p[a], vy = p[c + 1] - p[a + 1], vz = p[c + 2] - p[a + 2];
      var nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      n[a] += nx; n[a + 1] += ny; n[a + 2] += nz;
      n[b] += nx; n[b + 1] += ny; n[b + 2] += nz;
      n[c] += nx; n[c + 1] += ny; n[c + 2] += nz;
    }
    return n;
  }

  // Column-major 4x4 matrices, as WebGL expects.
  function perspective(fov, aspect, near, far) {
    var f = 1 / Math.tan(fov / 2), r = 1 / (near - far);
    return [f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * r, -1, 0, 0, 2 * far * near * r, 0];
  }

  // The camera's axes for an orbit (azimuth about +y from +z, elevation towards +y).
  function orbitAxes(azimuth, elevation) {
    var ce = Math.cos(elevation), se = Math.sin(elevation), ca = Math.cos(azimuth), sa = Math.sin(azimuth);
    var back = [ce * sa, se, ce * ca];
    var right = [ca, 0, -sa];
    var up = [back[1] * right[2] - back[2] * right[1], back[2] * right[0] - back[0] * right[2], back[0] * right[1] - back[1] * right[0]];
    return {right: right, up: up, back: back};
  }

  function compile(kind, source) {
    var shader = gl.createShader(kind);
    gl.shaderSource(shader, source);
    gl.compileShader(shader);
    if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(shader));
    return shader;
  }

  function setStatus(text) {
    if (status) status.textContent = text;
  }

  function draw() {
    if (!gl) return;
    fit();
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clearColor(BACKGROUND[0], BACKGROUND[1], BACKGROUND[2], 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    if (!current) return;
    var r = current.radius, distance = view.zoom * r / Math.sin(FOV / 2);
    var axes = orbitAxes(view.azimuth, view.elevation);
    var R = [axes.right, axes.up, axes.back];
    // modelview: rows of R, then move the eye (at distance along back) to the origin
    var mv = [R[0][0], R[1][0], R[2][0], 0, R[0][1], R[1][1], R[2][1], 0, R[0][2], R[1][2], R[2][2], 0, 0, 0, -distance, 1];
    var rot = [R[0][0], R[1][0], R[2][0], R[0][1], R[1][1], R[2][1], R[0][2], R[1][2], R[2][2]];
    var near = Math.max(distance - 1.5 * r, distance * 0.01), far = distance + 1.5 * r;
    // headlight raised a little above and to the left of the eye, as in scanmesh.render
    var lx = -0.25, ly = 0.35, lz = 1.0, ll = Math.sqrt(lx * lx + ly * ly + lz * lz);
    gl.useProgram(program);
    gl.uniformMatrix4fv(gl.getUniformLocation(program, "projection"), false, perspective(FOV, canvas.width / canvas.height, near, far));
    gl.uniformMatrix4fv(gl.getUniformLocation(program, "modelview"), false, mv);
    gl.uniformMatrix3fv(gl.getUniformLocation(program, "rotation"), false, rot);
    gl.uniform3f(gl.getUniformLocation(program, "light"), lx / ll, ly / ll, lz / ll);
    gl.uniform1f(gl.getUniformLocation(program, "ambient"), AMBIENT);
    gl.uniform2f(gl.getUniformLocation(program, "depthRange"), distance - r, 2 * r);
    gl.uniform1f(gl.getUniformLocation(program, "roundPoints"), current.points ? 1 : 0);
    gl.uniform1f(gl.getUniformLocation(program, "pointSize"), current.points ? pointSize(current.count, view.zoom) : 1);
    // [name, buffer or null, component type, normalized, constant when there is no buffer]
    var attributes = [
      ["position", current.buffers.position, gl.FLOAT, false, null],
      ["normal", current.buffers.normal, current.points ? gl.BYTE : gl.FLOAT, current.points, [0, 0, 0]],
      ["color", current.buffers.color, gl.UNSIGNED_BYTE, true, COLOR]
    ];
    for (var i = 0; i < attributes.length; i++) {
      var a = attributes[i], location = gl.getAttribLocation(program, a[0]);
      if (a[1]) {
        gl.bindBuffer(gl.ARRAY_BUFFER, a[1]);
        gl.enableVertexAttribArray(location);
        gl.vertexAttribPointer(location, 3, a[2], a[3], 0, 0);
      } else {
        gl.disableVertexAttribArray(location);
        gl.vertexAttrib3fv(location, a[4]);
      }
    }
    if (current.points) return gl.drawArrays(gl.POINTS, 0, current.count);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, current.buffers.index);
    gl.drawElements(gl.TRIANGLES, current.count, current.indexType, 0);
  }

  // Points about as wide as their spacing on the screen: n points spread over the front of
  // an object whose radius spans about half the canvas height (at zoom 1), 1 to 8 pixels.
  function pointSize(n, zoom) {
    var radius = 0.48 * canvas.height / zoom;
    var range = gl.getParameter(gl.ALIASED_POINT_SIZE_RANGE);
    return Math.max(1, Math.min(8, range[1], 1.2 * radius * Math.sqrt(2 * Math.PI / n)));
  }

  // A data-fill canvas: its drawing buffer follows its size on the page.
  function fit() {
    if (!canvas.hasAttribute("data-fill")) return;
    var ratio = window.devicePixelRatio || 1;
    var width = Math.max(1, Math.round(canvas.clientWidth * ratio)), height = Math.max(1, Math.round(canvas.clientHeight * ratio));
    if (canvas.width !== width || canvas.height !== height) {
      canvas.width = width;
      canvas.height = height;
    }
  }

  function redraw() {
    window.requestAnimationFrame(draw);
  }

  // A buffer holding ``array`` (null for none).
  function buffer(target, array) {
    if (!array) return null;
    var b = gl.createBuffer();
    gl.bindBuffer(target, b);
    gl.bufferData(target, array, gl.STATIC_DRAW);
    return b;
  }

  function upload(key) {
    var data = meshes[key];
    if (current) {
      for (var name in current.buffers) if (current.buffers[name]) gl.deleteBuffer(current.buffers[name]);
    }
    var indices = data.indices, indexType = gl.UNSIGNED_INT;
    var wide = typeof WebGL2RenderingContext !== "undefined" && gl instanceof WebGL2RenderingContext;
    if (indices && !wide && !gl.getExtension("OES_element_index_uint")) {
      if (data.vertices > 65535) {
        setStatus(data.label + ": too many vertices for this browser's WebGL");
        current = null;
        return redraw();
      }
      indices = new Uint16Array(indices);
      indexType = gl.UNSIGNED_SHORT;
    }
    var buffers = {
      position: buffer(gl.ARRAY_BUFFER, data.positions), normal: buffer(gl.ARRAY_BUFFER, data.normals),
      color: buffer(gl.ARRAY_BUFFER, data.colors), index: buffer(gl.ELEMENT_ARRAY_BUFFER, indices)
    };
    var count = indices ? indices.length : data.positions.length / 3;
    current = {key: key, points: !indices, count: count, indexType: indexType, radius: data.radius, buffers: buffers};
    view.initial = data.view || [35, 25];
    reset();
    var shown;
    if (indices) {
      var note = data.decimated_from ? " (decimated from " + data.decimated_from.toLocaleString() + " faces)" : "";
      shown = data.vertices.toLocaleString() + " vertices, " + data.faces.toLocaleString() + " faces" + note;
    } else {
      shown = data.points.toLocaleString() + " points" + (data.sampled_from ? " (sampled from " + data.sampled_from.toLocaleString() + ")" : "");
    }
    setStatus(data.label + ": " + shown);
  }

  function reset() {
    view.azimuth = view.initial[0] * Math.PI / 180;
    view.elevation = view.initial[1] * Math.PI / 180;
    view.zoom = 1;
    redraw();
  }

  // Show the mesh ``key`` (its script is loaded on first use). ``src``: the script's path.
  function show(key, src) {
    wanted = key;
    var select = document.getElementById("viewer-select");
    if (select && select.value !== key) select.value = key;
    if (meshes[key]) return upload(key);
    setStatus("loading " + key + " ...");
    if (!requested[key]) {
      requested[key] = true;
      var script = document.createElement("script");
      script.src = src;
      script.onerror = function () { setStatus("could not load " + src); };
      document.head.appendChild(script);
    }
  }

  function receive(key, data) {
    var positions = decode(data.positions, Float32Array);
    var points = data.kind === "points";
    var indices = points ? null : decode(data.indices, Uint32Array);
    var radius = 0;
    for (var i = 0; i < positions.length; i += 3) {
      var d = positions[i] * positions[i] + positions[i + 1] * positions[i + 1] + positions[i + 2] * positions[i + 2];
      if (d > radius) radius = d;
    }
    meshes[key] = {
      label: data.label, vertices: data.vertices, faces: data.faces, decimated_from: data.decimated_from,
      points: data.points, sampled_from: data.sampled_from, view: data.view, positions: positions, indices: indices,
      normals: points ? (data.normals ? decode(data.normals, Int8Array) : null) : vertexNormals(positions, indices),
      colors: data.colors ? decode(data.colors, Uint8Array) : null, radius: Math.sqrt(radius) || 1
    };
    if (gl && wanted === key) upload(key);
  }

  function attachControls() {
    var dragging = null;
    canvas.addEventListener("mousedown", function (e) { dragging = [e.clientX, e.clientY]; e.preventDefault(); });
    window.addEventListener("mouseup", function () { dragging = null; });
    window.addEventListener("mousemove", function (e) {
      if (!dragging) return;
      view.azimuth -= 0.01 * (e.clientX - dragging[0]);
      view.elevation = Math.max(-1.55, Math.min(1.55, view.elevation + 0.01 * (e.clientY - dragging[1])));
      dragging = [e.clientX, e.clientY];
      redraw();
    });
    canvas.addEventListener("wheel", function (e) {
      e.preventDefault();
      view.zoom = Math.max(0.05, Math.min(20, view.zoom * Math.exp(0.001 * e.deltaY)));
      redraw();
    }, {passive: false});
    canvas.addEventListener("dblclick", reset);
  }

  function start() {
    canvas = document.getElementById("viewer");
    status = document.getElementById("viewer-status");
    if (!canvas) return;
    var options = {antialias: true, preserveDrawingBuffer: true};
    gl = canvas.getContext("webgl2", options) || canvas.getContext("webgl", options);
    if (!gl) return setStatus("this browser has no WebGL: the pictures below show the same meshes");
    try {
      program = gl.createProgram();
      gl.attachShader(program, compile(gl.VERTEX_SHADER, VERTEX_SHADER));
      gl.attachShader(program, compile(gl.FRAGMENT_SHADER, FRAGMENT_SHADER));
      gl.bindAttribLocation(program, 0, "position"); // attribute 0 always has a buffer (some drivers need it)
      gl.linkProgram(program);
      if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(program));
    } catch (err) {
      gl = null;
      return setStatus("WebGL shader error: " + err.message);
    }
    gl.enable(gl.DEPTH_TEST);
    attachControls();
    window.addEventListener("resize", redraw);
    var list = window.scanmeshMeshes || [];
    var select = document.getElementById("viewer-select");
    if (select) select.addEventListener("change", function () {
      for (var i = 0; i < list.length; i++) if (list[i].key === select.value) show(list[i].key, list[i].src);
    });
    var buttons = document.querySelectorAll("[data-mesh]");
    for (var b = 0; b < buttons.length; b++) buttons[b].addEventListener("click", function (e) {
      show(e.currentTarget.getAttribute("data-mesh"), e.currentTarget.getAttribute("data-src"));
      canvas.scrollIntoView({behavior: "smooth"});
    });
    redraw();
    if (list.length) show(list[0].key, list[0].src);
    else setStatus("no meshes to show");
  }

  window.scanmeshViewer = {receive: receive, show: show};
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
