// IWER's dev UI (its own three.js and React), bundled apart from the page and loaded only when
// the page emulates a headset for a person (xr.js).
export { DevUI } from '@iwer/devui';
