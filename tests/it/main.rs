//! The one integration-test binary (one link on two cores); modules by area.

mod campaign;
mod cli;
mod engine;
mod fuzz;
mod game;
mod gui;
mod hardware;
mod render;
mod robix;
mod robot;
mod scenes;
mod serial;
mod sitl;
mod support;
mod vision;
mod world;
