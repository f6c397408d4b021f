cmake_minimum_required(VERSION 3.22)
project(ssmm_pin LANGUAGES CXX)
add_subdirectory(src/symgen)
