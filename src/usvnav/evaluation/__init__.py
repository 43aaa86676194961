"""What reads trained runs and plans: metrics, the eval JSON, figures, and export (GeoJSON, QGC WPL, CSV)."""
