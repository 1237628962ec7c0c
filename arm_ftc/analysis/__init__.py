"""Reading runs back from bags, their metrics, and the figures and reports built on them."""
