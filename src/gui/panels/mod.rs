//! The panels around the node editor and the viewport: the menu bar, the transport
//! (playback, timeline and status), the inspector and the node finder window.

mod finder;
mod inspector;
mod keys;
mod menu;
mod transport;
