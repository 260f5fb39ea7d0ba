// ReDoc on /redoc (the standalone bundle from the fastapi-offline package, served by this server: no CDN).
/* global Redoc */
window.addEventListener("DOMContentLoaded", () => {
  Redoc.init("/openapi.json", { hideDownloadButton: false, expandResponses: "200,201" }, document.getElementById("redoc"));
});
