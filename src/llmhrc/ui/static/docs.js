// The API docs (Swagger UI from the swagger-ui-bundle-v2 package, served locally). An external file, not an
// inline script, so that /docs runs under a CSP without 'unsafe-inline'. The token given to "Authorize" is
// kept only for this page's life: persistAuthorization is off, so it is never written to localStorage.
"use strict";

window.ui = SwaggerUIBundle({
  url: "/openapi.json",
  dom_id: "#swagger-ui",
  layout: "BaseLayout",
  deepLinking: true,
  persistAuthorization: false,
  presets: [SwaggerUIBundle.presets.apis],
});
