// Swagger UI for the API, from files served by the API itself (no CDN). Requests carry the token
// the UI signed in with, so that a private /openapi.json (PUBLIC_DOCS unset) loads for the admin.
(function () {
  const token = localStorage.getItem("ailp.token");
  window.ui = SwaggerUIBundle({
    url: "/openapi.json",
    dom_id: "#swagger-ui",
    deepLinking: true,
    requestInterceptor: (req) => {
      if (token && !req.headers.Authorization) req.headers.Authorization = "Bearer " + token;
      return req;
    },
  });
})();
