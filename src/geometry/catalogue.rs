//! The built-in catalogue of the six YCB objects (helper A owns this).
