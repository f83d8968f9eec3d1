// Starts ReDoc on /redoc from the vendored standalone bundle (no inline script: the CSP forbids it).
Redoc.init("/openapi.json", {}, document.getElementById("redoc"));
