// The new-study form: a k_f is required where the chosen controller has a gain (a blank
// one is refused by the server too, never read as 0), and not where it feeds nothing back.
"use strict";
document.querySelectorAll("select[data-kf]").forEach((select) => {
  const input = select.form && select.form.elements.namedItem(select.dataset.kf);
  if (!input) return;
  const sync = () => {
    const option = select.options[select.selectedIndex];
    input.required = Boolean(option) && option.dataset.hasGain === "true";
  };
  select.addEventListener("change", sync);
  sync();
});
