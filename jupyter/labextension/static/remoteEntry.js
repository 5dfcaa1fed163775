/*
 * scapekit-course: a JupyterLab 4 extension, written by hand (no build step, no imports).
 *
 * JupyterLab picks the viewer of a double-clicked file from its *name* alone: the file types
 * that match it (a pattern first, then the extension) and their default widget factory.
 * A .py is of type "python", whose default is the text editor, so jupytext's text notebooks
 * open as scripts. This plugin registers one more file type, "scapekit-course-notebook",
 * whose pattern matches only the course's notebooks (01_model_building.py ...
 * 06_animation_export.py, and copies whose names start the same way) and whose default
 * viewer is jupytext's "Jupytext Notebook". Every other .py on the machine still opens in
 * the editor, and "Open With" still offers both.
 *
 * The file is a webpack module-federation container in the shape JupyterLab's loader
 * expects (bootstrap.js: window._JUPYTERLAB[name].init(shareScope), .get("./extension")).
 * It shares no modules, so init has nothing to do. Tested by tests/test_browser.py.
 */
var _JUPYTERLAB;
(function () {
  "use strict";
  var COURSE = [
    "model_building", "fitting", "rig_transfer", "skin_weights", "reshaping", "animation_export"
  ];
  var FILE_TYPE = "scapekit-course-notebook";
  var VIEWER = "Jupytext Notebook"; // jupytext's widget factory (jupyterlab-jupytext)

  function notebookIcon(app) {
    var notebook = app.docRegistry.getFileType("notebook");
    return notebook ? notebook.icon : undefined;
  }

  var plugin = {
    id: "scapekit-course:plugin",
    description: "Open the scapekit course's text notebooks as notebooks.",
    autoStart: true,
    activate: function (app) {
      app.docRegistry.addFileType(
        {
          name: FILE_TYPE,
          displayName: "scapekit course notebook",
          contentType: "notebook",
          extensions: [],
          mimeTypes: ["text/x-python"],
          pattern: "^0[1-9]_(" + COURSE.join("|") + ")[^/]*\\.py$",
          icon: notebookIcon(app),
        },
        [VIEWER]
      );
    },
  };

  var module = { __esModule: true, default: plugin };
  _JUPYTERLAB = typeof _JUPYTERLAB === "undefined" ? {} : _JUPYTERLAB;
  _JUPYTERLAB["scapekit-course"] = {
    init: function () {},
    get: function (request) {
      if (request !== "./extension") {
        return Promise.reject(new Error("scapekit-course has no module " + request));
      }
      return Promise.resolve(function () { return module; });
    },
  };
})();
