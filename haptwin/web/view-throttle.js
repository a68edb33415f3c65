// Runs first in viser's client page (inserted by the console's /view/ route): caps the
// 3D view's drawing at the rate given by ?fps= (default 10 frames per second). The view
// draws in its own process, but software WebGL shares the machine's cores with the page.
"use strict";
(function capFrames() {
  const fps = Math.max(1, Math.min(60, +new URLSearchParams(location.search).get("fps") || 10));
  const period = 1000 / fps;
  const native = window.requestAnimationFrame.bind(window);
  const waiting = new Map();  // id -> callback, run together at the next allowed frame
  let nextId = 1, timer = null, last = -Infinity;
  window.requestAnimationFrame = (callback) => {
    const id = nextId++;
    waiting.set(id, callback);
    if (timer === null) {
      timer = setTimeout(() => native((now) => {
        timer = null;
        last = now;
        const due = [...waiting.values()];
        waiting.clear();
        for (const run of due) run(now);
      }), Math.max(0, last + period - performance.now()));
    }
    return id;
  };
  window.cancelAnimationFrame = (id) => { waiting.delete(id); };
})();
