// What the panels share: the lists last loaded and a tiny event bus, so one panel can ask
// for another's refresh ("demos", "models") without importing it.

export const state = { demos: [], models: [], viewerEnabled: false };

const listeners = new Map();

export function on(name, fn) {
  if (!listeners.has(name)) listeners.set(name, []);
  listeners.get(name).push(fn);
}

/** Run every listener of `name`; resolves when all have finished. */
export async function emit(name, ...args) {
  await Promise.all((listeners.get(name) || []).map((fn) => fn(...args)));
}
