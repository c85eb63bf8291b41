#include <cstdio>
int main() { std::puts("granpack"); return 0; }
