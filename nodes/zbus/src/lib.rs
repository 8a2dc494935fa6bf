//! zbus
