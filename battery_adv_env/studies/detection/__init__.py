"""Detection studies: ROC curves and AUC per attack and budget, and delays in the closed loop."""
