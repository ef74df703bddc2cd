//! Analytic models of the thesis, used as oracles for the simulation.
