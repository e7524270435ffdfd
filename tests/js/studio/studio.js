// The App of @foxglove/studio-base with what a browser build gives it: an in-memory app
// configuration, layout storage holding acv's layout (docs/foxglove/acv-studio.json, fetched as
// layout.json) under the id "acv", and the remote-file data source, so that
// index.html?layoutId=acv&ds=remote-file&ds.url=URL opens that layout on the MCAP at URL.
(async () => {
  const layoutData = await (await fetch("layout.json")).json();
  const now = new Date().toISOString();
  const layouts = new Map([["acv", {
    id: "acv", name: "acv", permission: "CREATOR_WRITE",
    baseline: { data: layoutData, savedAt: now }, working: undefined, syncInfo: undefined,
  }]]);
  const layoutStorage = {
    list: async () => [...layouts.values()],
    get: async (_ns, id) => layouts.get(id),
    put: async (_ns, layout) => { layouts.set(layout.id, layout); return layout; },
    delete: async (_ns, id) => { layouts.delete(id); },
    importLayouts: async () => {},
  };
  const settings = new Map([["telemetry.telemetryEnabled", false], ["telemetry.crashReportingEnabled", false],
                            ["ui.colorScheme", "dark"]]);
  const listeners = new Map();
  const appConfiguration = {
    get: (key) => settings.get(key),
    set: async (key, value) => { settings.set(key, value); (listeners.get(key) ?? []).forEach((f) => f(value)); },
    addChangeListener: (key, cb) => listeners.set(key, [...(listeners.get(key) ?? []), cb]),
    removeChangeListener: (key, cb) => listeners.set(key, (listeners.get(key) ?? []).filter((f) => f !== cb)),
  };
  await window.initI18n?.();
  const app = window.React.createElement(window.App, {
    deepLinks: [window.location.href],
    appConfiguration,
    dataSources: [new window.RemoteDataSourceFactory()],
    layoutStorage,
    extensionLoaders: [],
    enableLaunchPreferenceScreen: false,
    enableGlobalCss: true,
  });
  window.ReactDOM.render(app, document.getElementById("root"));
})().catch((error) => { document.title = `failed: ${error}`; console.error(error); });
