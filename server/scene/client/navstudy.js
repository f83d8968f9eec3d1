// navstudy's override of the viser 1.1.1 client page (see server/scene/client_page.py).
// Runs before viser's own code. The websocket path names the participant (their invite link,
// later a per-connection session key): it is kept out of the address bar, and the session key
// the server sends once connected is kept for a reload of this tab only (sessionStorage).
(function () {
  var KEY = "navstudy-ws";
  var replace = history.replaceState.bind(history);
  var ws = new URLSearchParams(location.search).get("websocket");
  if (!ws) {
    var saved = sessionStorage.getItem(KEY);
    if (saved) { ws = saved; replace(null, "", location.pathname + "?websocket=" + saved); }
  }
  var base = ws ? ws.replace(/\/(p|s)\/[^/?]*\/?$/, "") : null;
  // viser writes the websocket URL back into the address bar when it connects: once this tab
  // holds a session key, drop it (pages that never get a key keep their link for a reload).
  history.replaceState = function (state, title, url) {
    if (typeof url === "string" && url.indexOf("websocket=") >= 0 &&
        sessionStorage.getItem(KEY)) { url = location.pathname; }
    return replace(state, title, url);
  };
  function take() {
    var el = document.getElementById("navstudy-session");
    if (!el || !base) { return; }
    sessionStorage.setItem(KEY, base + "/s/" + el.getAttribute("data-key"));
    el.removeAttribute("data-key");
    el.id = "navstudy-session-taken";
    replace(null, "", location.pathname);
  }
  function watch() {
    new MutationObserver(take).observe(document.body, { childList: true, subtree: true });
  }
  if (document.readyState === "loading") { document.addEventListener("DOMContentLoaded", watch); }
  else { watch(); }
})();
