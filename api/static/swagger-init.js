// Swagger UI on /docs (assets from the fastapi-offline package, served by this server: no CDN).
// The token: "Authorize" (HTTPBearer) takes it; the dashboard's saved token (localStorage "aiea_token")
// is filled in when there is one, and Swagger UI keeps what is typed there across reloads.
/* global SwaggerUIBundle */
window.addEventListener("DOMContentLoaded", () => {
  const ui = SwaggerUIBundle({
    url: "/openapi.json",
    dom_id: "#swagger-ui",
    presets: [SwaggerUIBundle.presets.apis],
    layout: "BaseLayout",
    deepLinking: true,
    persistAuthorization: true,
    tryItOutEnabled: true,
    displayRequestDuration: true,
    onComplete: () => {
      let token = "";
      try {
        token = localStorage.getItem("aiea_token") || "";
      } catch {
        /* storage disabled */
      }
      if (token) ui.preauthorizeApiKey("HTTPBearer", token);
    },
  });
  window.ui = ui;
});
