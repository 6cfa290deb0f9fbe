"""Sans-I/O runtime: the component interface, clocks and the adapter that drives them."""
