"""Pictures (matplotlib, Agg): what people would rather look at than read, one module per figure.

signals.py   plot_detection: a session's two detector channels with the make/break instants (Fig. 6)
contour.py   plot_contour: a planar reconstruction's contour with the contacts and their normals
overlay.py   plot_overlay: reconstruction and reference in three views (and the arm's plane)
"""
