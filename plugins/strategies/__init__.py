"""Built-in decision procedures (plugin kind ``strategies``, section 3.4 of the tactile paper)."""
