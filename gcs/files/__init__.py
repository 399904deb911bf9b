"""Mission file formats: QGC WPL 110 (``waypoints``) and QGroundControl .plan (``plan``), over one model."""
