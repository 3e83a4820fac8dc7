"""The self-contained animation page (``animation.html``).

Meshcat's viewer inline, the scene, a legend with a time read-out and layer switches, and
the seek hook.

Everything the page shows that comes from data (robot and joint names, the keyframes,
the camera) is embedded as JSON in ``<script type="application/json">`` elements through
:func:`fjr_pin._io.script_json` (``<``, ``>``, ``&``, U+2028/9 escaped, so no name can
close the script or open a comment), read with ``JSON.parse``, and put into the page as
text nodes (``textContent``), never as markup.

URL fragment (``animation.html#t=1.25&controls=0``):

* ``t=SECONDS`` pauses at that time (seconds from the start of the run);
* ``controls=0`` hides meshcat's control panel; ``legend=0`` hides the legend;
  ``grid=0`` hides the floor grid;
* ``hide=motor,reference`` hides layers (the legend's check boxes do the same).

The live viewer's page (:func:`live_page_html`) has the same legend and fragment.

``window.fjrSeek(t)`` seeks from a browser console; ``window.fjrAnimation`` holds the
page's data (robot, duration, camera, layers).
"""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from fjr_pin._io import script_json

__all__ = ["LEGEND_PROPERTY", "live_page_html", "page_html"]

_STYLE = """
body {margin: 0;}
#meshcat-pane {width: 100vw; height: 100vh; overflow: hidden;}
#fjr-legend {position: absolute; left: 10px; bottom: 10px; padding: 6px 10px;
  background: rgba(255, 255, 255, 0.9); border: 1px solid #999; border-radius: 4px;
  font: 13px/1.5 sans-serif; color: #222; max-width: 46em;}
#fjr-legend .fjr-title {font-weight: bold;}
#fjr-legend label {display: block; cursor: pointer;}
#fjr-legend .fjr-swatch {display: inline-block; width: 1.6em; height: 0.9em;
  margin: 0 0.4em; vertical-align: middle; border: 1px solid #555;}
#fjr-legend .fjr-time {font-variant-numeric: tabular-nums; margin-top: 2px;}
"""

#: The legend: title, a check box and swatch per layer, the time; and the URL fragment.
#: ``fjrLegend(viewer, info)`` (re)builds it from ``info`` (robot, n_joints, t0,
#: duration, layers); the exported page calls it once, the live page each time the
#: scene's legend property changes.
_LEGEND_SCRIPT = r"""
window.fjrLegend = function (viewer, info) {
  var legend = document.getElementById("fjr-legend");
  legend.textContent = "";
  if (window.fjrClock) clearInterval(window.fjrClock);
  function add(tag, cls, text, parent) {
    var el = document.createElement(tag);
    if (cls) el.className = cls;
    if (text !== null) el.textContent = text;  // text nodes only, never markup
    (parent || legend).appendChild(el);
    return el;
  }
  if (info.robot !== undefined) {
    add("div", "fjr-title", info.robot + " (" + info.n_joints + " joint" +
        (info.n_joints === 1 ? ")" : "s)"));
  }
  function setLayer(name, on) {
    viewer.scene_tree.find(["meshcat", "fjr", name]).object.visible = on;
    viewer.set_dirty();
  }
  (info.layers || []).forEach(function (layer) {
    var row = add("label", "fjr-row", null);
    var box = add("input", null, null, row);
    box.type = "checkbox";
    box.checked = true;
    box.setAttribute("data-layer", layer.name);
    box.addEventListener("change", function () { setLayer(layer.name, box.checked); });
    add("span", "fjr-swatch", null, row).style.background = layer.css;
    add("span", null, layer.label, row);
  });
  var clock = add("div", "fjr-time", "");
  var t0 = info.t0 || 0, dur = info.duration || 0;
  function showTime() {
    var t = Math.min(dur, viewer.animator.time || 0);
    clock.textContent = "t = " + (t0 + t).toFixed(2) + " s  (of " + (t0 + dur).toFixed(2) +
      " s)";
  }
  window.fjrClock = setInterval(showTime, 50);
  window.fjrSeek = function (t) {
    var an = viewer.animator;
    an.pause();
    an.seek(t);
    an.display_progress(t);
    showTime();
  };
  window.fjrFromHash = function () {
    var p = new URLSearchParams(window.location.hash.replace(/^#/, ""));
    if (p.has("t")) window.fjrSeek(parseFloat(p.get("t")));
    if (p.get("controls") === "0") viewer.gui.domElement.style.display = "none";
    legend.style.display = p.get("legend") === "0" ? "none" : "";
    if (p.get("grid") === "0") {
      viewer.scene_tree.find(["Grid"]).object.visible = false;
      viewer.set_dirty();
    }
    var hide = (p.get("hide") || "").split(",");
    legend.querySelectorAll("input[data-layer]").forEach(function (box) {
      var on = hide.indexOf(box.getAttribute("data-layer")) < 0;
      box.checked = on;
      setLayer(box.getAttribute("data-layer"), on);
    });
  };
  window.fjrFromHash();
  showTime();
  if (!window.fjrHashBound) {
    window.fjrHashBound = true;
    window.addEventListener("hashchange", function () { window.fjrFromHash(); });
  }
};
"""

#: The live page's watcher: the legend comes with the scene, as the JSON string property
#: ``LEGEND_PROPERTY`` of the ``/fjr`` node, and is rebuilt whenever it changes.
_LIVE_SCRIPT = r"""
(function () {
  var shown = null;
  setInterval(function () {
    var top = viewer.scene_tree.children["meshcat"];
    var node = top && top.children["fjr"];
    var text = node && node.object[%(prop)s];
    if (typeof text === "string" && text !== shown) {
      shown = text;
      window.fjrLegend(viewer, JSON.parse(text));
    }
  }, 250);
})();
"""

#: The ``/fjr`` property that carries the legend to the live page (a JSON string).
LEGEND_PROPERTY = "fjr_legend"

_SCRIPT = r"""
(function () {
  function data(id) { return JSON.parse(document.getElementById(id).textContent); }
  var cmds = data("fjr-commands");
  for (var i = 0; i < cmds.length; i++) {
    var s = atob(cmds[i]), a = new Uint8Array(s.length);
    for (var k = 0; k < s.length; k++) a[k] = s.charCodeAt(k);
    viewer.handle_command_bytearray(a);
  }
  // the keyframes come as one float32 array per track (see _compact_animation)
  var anim = data("fjr-animation");
  if (anim) {
    var animations = anim.animations.map(function (a) {
      return {path: a.path, clip: {fps: a.fps, name: a.name, tracks: a.tracks.map(
        function (tr) {
          var s = atob(tr.values), b = new Uint8Array(s.length);
          for (var k = 0; k < s.length; k++) b[k] = s.charCodeAt(k);
          var v = new Float32Array(b.buffer), keys = [], w = tr.width;
          for (var i = 0; i * w < v.length; i++) {
            keys.push({time: i, value: Array.prototype.slice.call(v, i * w, (i + 1) * w)});
          }
          return {name: tr.name, type: tr.type, keys: keys};
        })}};
    });
    var opts = anim.options;
    if (opts.repetitions === null) opts.repetitions = Infinity;
    viewer.handle_command({type: "set_animation", animations: animations, options: opts,
                           path: anim.path});
  }
  var info = data("fjr-info");
  window.fjrAnimation = info;
  // meshes are sent once, with the links: each ghost shape takes the link shape's
  // geometry (three.js shares one geometry between meshes of different materials)
  (info.shared || []).forEach(function (pair) {
    function node(p) {  // a set_object's three.js object is the path's "<object>" child
      return viewer.scene_tree.find(p.split("/").filter(Boolean).concat(["<object>"]));
    }
    var dst = node(pair[0]).object, src = node(pair[1]).object;
    if (dst && src && dst.geometry && src.geometry) {
      dst.geometry.dispose();
      dst.geometry = src.geometry;
    }
  });
  var cam = info.camera;
  if (cam) {
    viewer.camera.position.set(cam.position[0], cam.position[1], cam.position[2]);
    viewer.controls.target.set(cam.target[0], cam.target[1], cam.target[2]);
    viewer.controls.update();
    viewer.set_dirty();
  }
  fjrLegend(viewer, info);
})();
"""


def _compact_animation(command: bytes | Mapping[str, Any]) -> dict[str, Any] | None:
    """A ``set_animation`` command as float32 arrays, or None for any other command.

    meshcat sends every keyframe as a map ``{"time": k, "value": [...]}`` of 64-bit
    floats, about 50 bytes a key; the page gets each track as one little-endian float32
    array (4 bytes a number; positions in metres and unit quaternions lose nothing
    visible) and rebuilds meshcat's command.  A track whose keys are not the frames
    0, 1, 2, … is left as it is (None).
    """
    import numpy as np
    import umsgpack

    if isinstance(command, bytes | bytearray):
        if b"set_animation" not in command[:64]:
            return None
        command = umsgpack.unpackb(command)
    cmd = command
    if cmd.get("type") != "set_animation":
        return None
    animations = []
    for a in cmd["animations"]:
        tracks = []
        for tr in a["clip"]["tracks"]:
            keys = tr["keys"]
            times = np.asarray([k["time"] for k in keys], dtype=float)
            if not keys or not np.allclose(times, np.arange(len(keys)), rtol=0, atol=1e-6):
                return None
            values = np.asarray([k["value"] for k in keys], dtype="<f4")
            tracks.append({"name": tr["name"], "type": tr["type"], "width": values.shape[1],
                           "values": base64.b64encode(values.tobytes()).decode("ascii")})
        animations.append({"path": a["path"], "fps": a["clip"]["fps"],
                           "name": a["clip"]["name"], "tracks": tracks})
    options = dict(cmd.get("options", {}))
    if options.get("repetitions") == float("inf"):
        options["repetitions"] = None  # JSON has no Infinity
    return {"animations": animations, "options": options, "path": cmd.get("path", "")}


def page_html(commands: Sequence[bytes], info: Mapping[str, Any] | None = None,
              *, title: str = "fjr_pin", animation: Mapping[str, Any] | None = None) -> str:
    """Build the animation page.

    The page: meshcat's ``main.min.js`` inline, ``commands`` (msgpack scene commands),
    ``animation`` (a lowered ``set_animation`` command, or one among ``commands``; its
    keyframes are sent as float32 arrays, :func:`_compact_animation`) and ``info`` (robot,
    n_joints, t0, duration, camera, layers, the shapes that share a mesh) as escaped JSON.
    """
    from meshcat.servers.zmqserver import VIEWER_ROOT

    js = Path(VIEWER_ROOT, "main.min.js").read_text(encoding="utf-8")
    scene: list[bytes] = []
    compact = None if animation is None else _compact_animation(animation)
    if animation is not None and compact is None:  # not in frames: meshcat's own command
        import umsgpack

        commands = [*commands, umsgpack.packb(dict(animation))]
    for c in commands:
        found = _compact_animation(c) if compact is None else None
        if found is None:
            scene.append(c)
        else:
            compact = found
    payload = script_json([base64.b64encode(c).decode("ascii") for c in scene])
    return (
        "<!DOCTYPE html>\n<html>\n<head><meta charset=\"utf-8\">"
        f"<title>{html.escape(title)}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
        "<div id=\"meshcat-pane\"></div>\n<div id=\"fjr-legend\"></div>\n"
        f"<script type=\"application/json\" id=\"fjr-commands\">{payload}</script>\n"
        f"<script type=\"application/json\" id=\"fjr-animation\">{script_json(compact)}"
        "</script>\n"
        f"<script type=\"application/json\" id=\"fjr-info\">{script_json(dict(info or {}))}"
        "</script>\n"
        f"<script>\n{js}\n</script>\n<script>\n{_LEGEND_SCRIPT}</script>\n<script>\n"
        "var viewer = new MeshCat.Viewer(document.getElementById(\"meshcat-pane\"));\n"
        f"{_SCRIPT}</script>\n</body>\n</html>\n"
    )


def live_page_html() -> str:
    """Build the live viewer's page: meshcat's own page with the legend of :func:`page_html`.

    Served by :func:`fjr_pin.viz.server.start_server` at ``/static/``.  The page loads
    meshcat's ``main.min.js`` from the server and connects to its websocket as meshcat's
    page does; the legend is built from the scene (the ``/fjr`` property
    :data:`LEGEND_PROPERTY`, which :func:`~fjr_pin.viz.scene.animate` sets) and follows
    it when another run is sent.  The URL fragment works as on the exported page.
    """
    watcher = _LIVE_SCRIPT % {"prop": script_json(LEGEND_PROPERTY)}
    return (
        "<!DOCTYPE html>\n<html>\n<head><meta charset=\"utf-8\"><title>fjr_pin viewer</title>\n"
        f"<style>{_STYLE}</style>\n</head>\n<body>\n"
        "<div id=\"meshcat-pane\"></div>\n<div id=\"fjr-legend\"></div>\n"
        "<script type=\"text/javascript\" src=\"main.min.js\"></script>\n"
        f"<script>\n{_LEGEND_SCRIPT}</script>\n<script>\n"
        "var viewer = new MeshCat.Viewer(document.getElementById(\"meshcat-pane\"));\n"
        "try { viewer.connect(); } catch (e) { console.info(\"not connected\", e); }\n"
        f"{watcher}</script>\n</body>\n</html>\n"
    )
