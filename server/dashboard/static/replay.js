// navstudy dashboard: replay a demonstration over its top-down plot (server/dashboard/replay.py
// sends the poses in the image's pixels). No inline scripts; the controls are a button, a range
// input and a select, so the keyboard works as everywhere else (Space/Enter, arrows, Home/End).
(function () {
  "use strict";

  function setup(fig) {
    if (fig.dataset.ready) return;
    fig.dataset.ready = "1";
    var frames = JSON.parse(fig.dataset.frames);
    var trail = fig.querySelector(".trail"), robot = fig.querySelector(".robot");
    var heading = fig.querySelector(".heading"), play = fig.querySelector(".replay-play");
    var pos = fig.querySelector(".replay-pos"), speed = fig.querySelector(".replay-speed");
    var out = fig.querySelector(".replay-time");
    var label = play.textContent, total = frames[frames.length - 1][0];
    var t = 0, last = null, raf = null;

    function indexAt(time) {  // the last frame at or before ``time`` (binary search)
      var lo = 0, hi = frames.length - 1;
      while (lo < hi) {
        var mid = (lo + hi + 1) >> 1;
        if (frames[mid][0] <= time) lo = mid; else hi = mid - 1;
      }
      return lo;
    }

    function draw() {
      var i = indexAt(t), f = frames[i];
      robot.setAttribute("cx", f[1]); robot.setAttribute("cy", f[2]);
      heading.setAttribute("x1", f[1]); heading.setAttribute("y1", f[2]);
      heading.setAttribute("x2", f[3]); heading.setAttribute("y2", f[4]);
      trail.setAttribute("points", frames.slice(0, i + 1).map(function (g) {
        return g[1] + "," + g[2];
      }).join(" "));
      pos.value = i;
      fig.dataset.frame = i;
      out.textContent = t.toFixed(1) + " s of " + total.toFixed(1) + " s";
    }

    function stop(state) {
      if (raf) cancelAnimationFrame(raf);
      raf = null; last = null;
      fig.dataset.state = state;
      play.textContent = label;
    }

    function step(now) {
      if (last !== null) t = Math.min(total, t + (now - last) / 1000 * Number(speed.value));
      last = now;
      draw();
      if (t >= total) { stop("ended"); return; }
      raf = requestAnimationFrame(step);
    }

    play.addEventListener("click", function () {
      if (fig.dataset.state === "playing") { stop("paused"); return; }
      if (t >= total) t = 0;
      fig.dataset.state = "playing";
      play.textContent = label.replace("Play", "Pause");
      raf = requestAnimationFrame(step);
    });
    pos.addEventListener("input", function () {
      stop("paused");
      t = frames[Number(pos.value)][0];
      draw();
    });
    draw();
  }

  function scan(root) {
    (root.querySelectorAll ? root : document).querySelectorAll("figure.replay").forEach(setup);
  }
  document.addEventListener("DOMContentLoaded", function () { scan(document); });
  document.addEventListener("htmx:load", function (ev) { scan(ev.target.parentNode || document); });
})();
