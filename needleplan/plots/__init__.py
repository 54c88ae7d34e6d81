"""matplotlib figures. Every function takes ``ax=None``, returns the figure and never calls
show(); matplotlib is imported inside the functions (lazily), with the Agg backend when no
figure is given so that the library works headless."""
