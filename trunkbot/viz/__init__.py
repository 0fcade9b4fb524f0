"""Everything that draws: the 2-D pictures (PNG, GIF), the 3-D page (HTML) and the plots.

Drawing only reads what a run produced (the trajectory, the scene, the telemetry); it never
feeds back into the run. Matplotlib is imported only when a picture is asked for.
"""
