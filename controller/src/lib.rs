//! kmpc controller: the MPC formulations (arriving with the KMPC issue).
#![warn(missing_docs)]
