// WAI-ARIA tabs: click or arrow keys / Home / End move the selection.
export function tabs(list, onSelect) {
  const items = [...list.querySelectorAll('[role="tab"]')];
  const select = (tab, focus) => {
    for (const t of items) {
      const on = t === tab;
      t.setAttribute("aria-selected", String(on));
      t.tabIndex = on ? 0 : -1;
    }
    if (focus) tab.focus();
    onSelect(tab);
  };
  for (const t of items) {
    t.addEventListener("click", () => select(t, false));
    t.addEventListener("keydown", (ev) => {
      const i = items.indexOf(t);
      let j = null;
      if (ev.key === "ArrowRight") j = (i + 1) % items.length;
      else if (ev.key === "ArrowLeft") j = (i - 1 + items.length) % items.length;
      else if (ev.key === "Home") j = 0;
      else if (ev.key === "End") j = items.length - 1;
      if (j !== null) { ev.preventDefault(); select(items[j], true); }
    });
  }
  return { select: (kind) => select(items.find((t) => t.dataset.kind === kind), false) };
}
