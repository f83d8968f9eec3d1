// navstudy dashboard: "Copy link" buttons (no inline scripts, so a strict CSP holds)
document.addEventListener("click", function (ev) {
  var btn = ev.target.closest("button[data-copy]");
  if (!btn) return;
  var input = document.getElementById(btn.dataset.copy);
  var done = function () { btn.textContent = "Copied"; btn.setAttribute("aria-live", "polite"); };
  if (navigator.clipboard && window.isSecureContext) {
    navigator.clipboard.writeText(input.value).then(done, function () {
      input.select(); document.execCommand("copy"); done();
    });
  } else { input.select(); document.execCommand("copy"); done(); }
});
