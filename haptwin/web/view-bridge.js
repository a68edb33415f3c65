// Runs first in viser's client page (inserted by the console's /view/ route). The console
// page frames the view from its partner loopback name (127.0.0.1 <-> localhost), another
// site, so Chromium draws it in a process of its own. The page hands over, in the
// address's fragment (never sent to a server nor in a Referer):
//   key     the view key: viser's websocket address (?websocket=…/view?key=…) carries it,
//           as the console's cookie does not reach this site;
//   parent  the page's origin: the only one this frame talks to.
// The fragment leaves the address at once; the key stays in this frame's own address, which
// only this frame and the console's server see. The frame tells the page when its
// websocket opens and closes. viser's own panel is placed by the server through viser's
// API (scene_view.SceneView.show_panel: a minimised bar unless asked for), not here.
"use strict";
(function bridge() {
  const given = new URLSearchParams(location.hash.slice(1));
  const key = given.get("key") || "";
  const parent = given.get("parent") || "";
  // viser's client opens its websocket (in a worker) to ?websocket= when given: the
  // relay's address with the key. The fragment leaves the address.
  const search = new URLSearchParams(location.search);
  if (key) {
    const relay = new URL("/view", location.href);
    relay.protocol = location.protocol === "https:" ? "wss:" : "ws:";
    relay.search = new URLSearchParams({ key });
    search.set("websocket", relay.href);
  }
  history.replaceState(null, "", `${location.pathname}${search.size ? "?" + search : ""}`);

  // Read by the page (through messages) and by the browser tests.
  const state = { opens: 0, closes: 0, loadedAt: Date.now(), open: false };
  window.haptwinView = state;
  const tell = () => {
    if (parent && window.parent !== window) {
      window.parent.postMessage({ haptwin: "view", open: state.open, opens: state.opens }, parent);
    }
  };

  // viser's client talks to its websocket from a worker, which says "connected" and
  // "closed": watched here to tell the page.
  const NativeWorker = window.Worker;
  window.Worker = class WatchedWorker extends NativeWorker {
    constructor(url, options) {
      super(url, options);
      this.addEventListener("message", (event) => {
        const type = event.data && event.data.type;
        if (type === "connected") { state.opens += 1; state.open = true; tell(); }
        if (type === "closed") { state.closes += 1; state.open = false; tell(); }
      });
    }
  };

  window.addEventListener("message", (event) => {
    if (event.source !== window.parent || event.origin !== parent || !event.data) return;
    if (event.data.haptwin === "hello") tell();
  });
})();
