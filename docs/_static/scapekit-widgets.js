// Tell RequireJS where this site keeps the widget code the pages' widget state names, so the
// ipywidgets embed manager loads it from here and never from a CDN. Loaded after require.js
// and before embed-amd.js (docs/conf.py, nb_ipywidgets_js).
//
// The @jupyter-widgets/* modules are defined inside embed-amd.js; they are mapped here too
// because each finds its web fonts (Font Awesome, for the Play button's icons and the like)
// next to its own module URL, which RequireJS derives from these paths.
(function () {
  var here = document.currentScript.src.split("?")[0];
  var vendor = here.slice(0, here.lastIndexOf("/") + 1) + "vendor/";
  window.requirejs.config({
    paths: {
      "jupyter-threejs": vendor + "jupyter-threejs/index",
      three: vendor + "jupyter-threejs/three",
      "@jupyter-widgets": vendor + "html-manager",
      "@jupyter-widgets/html-manager/dist": vendor + "html-manager",
    },
  });
})();
